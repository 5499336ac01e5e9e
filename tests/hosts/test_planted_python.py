"""A Python another local user could have put in place is never run: ``script_host.c``
instantiates the plant, with no environment (or only PATH, as ``env -i PATH=...``), after
``resources/python.txt`` was pointed at a "python" that leaves a mark when it runs and
then runs this environment's Python.

* Under a folder anyone can write to (itself, a folder above it, or through a symbolic
  link), world-writable itself, or owned by another user, it must not run:
  fmi2Instantiate returns NULL with one log line saying why, or takes a later candidate
  from PATH and says in a warning which one it did not run.
* In a world-writable folder with the sticky bit (as /tmp), owned by the host's user, it
  is run; so is /usr/bin/python3 (for every user), and this environment's venv.
"""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest

from tests.hosts.test_c_host import _compile
from tests.hosts.test_statuses import SCRIPT_HOST

PLANTED = """#!/bin/sh
echo ran >> {mark}
exec {python} "$@"
"""
NOBODY = 65534


def plant(path: Path, mark: Path, mode: int = 0o755) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(PLANTED.format(mark=mark, python=sys.executable))
    path.chmod(mode)
    return path


def world_writable(folder: Path, sticky: bool = False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    folder.chmod(0o1777 if sticky else 0o777)
    return folder


def _candidates(tmp: Path, mark: Path) -> dict[str, Path]:
    """case -> the path python.txt names"""
    linked = tmp / "safe-with-link" / "python3"
    linked.parent.mkdir(parents=True)
    linked.symlink_to(plant(world_writable(tmp / "ww-target") / "python3", mark))
    through = tmp / "link-to-ww"
    through.symlink_to(world_writable(tmp / "ww-folder"))
    plant(tmp / "ww-folder" / "python3", mark)
    cases = {
        "world-writable folder": plant(world_writable(tmp / "ww") / "python3", mark),
        "world-writable file": plant(tmp / "safe" / "python3", mark, 0o777),
        "world-writable folder above": plant(world_writable(tmp / "ww-above") / "sub" /
                                             "python3", mark),
        "link into a world-writable folder": linked,
        "through a linked world-writable folder": through / "python3",
    }
    if os.geteuid() == 0:  # only root can give a file away
        other = plant(tmp / "other-owner" / "python3", mark)
        os.chown(other, NOBODY, NOBODY)
        cases["owned by another user"] = other
        folder = plant(tmp / "other-folder" / "bin" / "python3", mark)
        os.chown(folder.parent, NOBODY, NOBODY)
        cases["folder owned by another user"] = folder
    return cases


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return _compile(SCRIPT_HOST, tmp_path_factory)


@pytest.fixture
def fmu(plant_fmu_path, tmp_path):
    """(the unpacked plant, its identifier, its GUID)"""
    folder = tmp_path / "fmu"
    with zipfile.ZipFile(plant_fmu_path) as z:
        z.extractall(folder)
    md = fmpy.read_model_description(str(plant_fmu_path))
    return folder, md.coSimulation.modelIdentifier, md.guid


def instantiate(host, fmu, build: str, env: dict) -> subprocess.CompletedProcess:
    folder, identifier, guid = fmu
    config = folder / "resources" / "python.txt"
    config.write_text(f"build = {build}\npython = \n")
    return subprocess.run([str(host), str(folder), identifier, guid], capture_output=True,
                          text=True, env=env, timeout=300)


def log_lines(r) -> list[str]:
    return [line for line in r.stderr.splitlines() if line.startswith("[")]


def check_refused(host, fmu, tmp: Path):
    """Every planted candidate is left alone, with the reason in the log line."""
    mark = tmp / "ran"
    for case, path in _candidates(tmp / "planted", mark).items():
        r = instantiate(host, fmu, str(path), {})
        assert not mark.exists(), f"{case}: {path} was run"
        assert r.stdout.strip() == "instantiate NULL", (case, r.stdout, r.stderr[-2000:])
        lines = log_lines(r)
        assert len(lines) == 1, (case, lines)
        why = "owned by user" if "owned" in case else "writable by every user"
        assert f"build: {path} was not run: " in lines[0] and why in lines[0], (case, lines)


def check_later_candidate_taken(host, fmu, tmp: Path):
    """A planted build interpreter, a good one on PATH: that one runs, and a warning
    says which was not run."""
    mark = tmp / "ran"
    path = plant(world_writable(tmp / "ww") / "python3", mark)
    r = instantiate(host, fmu, str(path), {"PATH": str(Path(sys.executable).parent)})
    assert not mark.exists()
    assert r.stdout.strip() == "instantiate OK", r.stderr[-2000:]
    lines = log_lines(r)
    assert len(lines) == 1 and lines[0].startswith("[Warning]"), lines
    assert f"running {Path(sys.executable).parent}/python3" in lines[0], lines
    assert f"build: {path} was not run: " in lines[0], lines


def test_planted_pythons_are_not_run(host, fmu, tmp_path):
    check_refused(host, fmu, tmp_path)


def test_a_planted_build_python_gives_way_to_path_with_a_warning(host, fmu, tmp_path):
    check_later_candidate_taken(host, fmu, tmp_path)


def test_sticky_folders_system_and_venv_pythons_still_run(host, fmu, tmp_path):
    mark = tmp_path / "ran"
    sticky = plant(world_writable(tmp_path / "sticky", sticky=True) / "python3", mark)
    r = instantiate(host, fmu, str(sticky), {})
    assert mark.exists() and "was not run" not in r.stderr, r.stderr[-2000:]
    if Path("/usr/bin/python3").exists():  # tried, whether or not it has the packages
        r = instantiate(host, fmu, "", {"PATH": "/usr/bin"})
        assert "/usr/bin/python3" in r.stderr or r.stdout.strip() == "instantiate OK"
        assert "/usr/bin/python3 was not run" not in r.stderr, r.stderr[-2000:]
    r = instantiate(host, fmu, sys.executable, {})  # this environment's (a venv in /tmp here)
    assert r.stdout.strip() == "instantiate OK" and not log_lines(r), r.stderr[-2000:]
