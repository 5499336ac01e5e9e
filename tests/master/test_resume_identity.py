"""``cosim resume`` continues only its own run: run.json, checkpoint.bin,
results.csv.partial and baseline.csv are checked against each other before any file is
touched, and the FMUs come from the user's own FMU folder, never from the one run.json
names. Through the command line, as a user (or someone who sent the folder) meets it."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from cosim.engine.folder import run_into
from tests.master.test_checkpoint import _interrupted_run, _summary, cli_env

PLANT_SET = {"plant": {"compressibility": 0.9 * 5.7e-10}}


def cosim_resume(folder, tmp_path, fmu_dir):
    cwd, env = cli_env(tmp_path, fmu_dir)
    return subprocess.run([sys.executable, "-m", "cosim.cli", "resume", str(folder),
                           "--no-plots", "--quiet"], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=600)


@pytest.fixture(scope="module")
def runs(short_scenario, fmu_dir, tmp_path_factory):
    """Two interrupted runs, the scenario's and a --set run's, and an uninterrupted one."""
    base = tmp_path_factory.mktemp("runs")
    _interrupted_run(short_scenario, fmu_dir, base / "mine")
    _interrupted_run(short_scenario.with_options(overrides=PLANT_SET), fmu_dir, base / "other")
    run_into(short_scenario, base / "reference", fmu_dir)
    return base


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _meta(folder, **changes):
    """The checkpoint's meta; with ``changes``, written back in a valid container."""
    from cosim.engine import checkpoint
    from fmi_facade import state_blob
    path = folder / "checkpoint.bin"
    items = state_blob.decode(path.read_bytes(), checkpoint._KIND, checkpoint._DIGEST)
    meta = json.loads(items["meta"].tobytes())
    if changes:
        meta.update(changes)
        items["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
        path.write_bytes(state_blob.encode(checkpoint._KIND, checkpoint._DIGEST, items))
    return meta


def _edit_run(folder, edit):
    run = json.loads((folder / "run.json").read_text())
    edit(run)
    (folder / "run.json").write_text(json.dumps(run))


def _cut(folder, pad=False):
    """The partial cut to 1000 bytes short of the checkpoint's rows."""
    partial, size = folder / "results.csv.partial", _meta(folder)["csv_bytes"]
    os.truncate(partial, size - 1000)
    if pad:  # what `truncate -s SIZE` does to a file cut short
        os.truncate(partial, size)


def _changed_row(folder):
    partial = folder / "results.csv.partial"
    lines = partial.read_bytes().split(b"\n")
    lines[5] = lines[5].replace(b"1", b"2", 1)
    partial.write_bytes(b"\n".join(lines))


TAMPERED = {
    "another scenario's run.json":
        (lambda mine, other: shutil.copy(other / "run.json", mine), "checkpoint.bin"),
    "another run's checkpoint and partial":
        (lambda mine, other: [shutil.copy(other / n, mine) for n in
                              ("checkpoint.bin", "results.csv.partial")], "checkpoint.bin"),
    "a --set run's checkpoint":
        (lambda mine, other: shutil.copy(other / "checkpoint.bin", mine), "checkpoint.bin"),
    "a re-encoded checkpoint at k = 10^7":
        (lambda mine, other: _meta(mine, k=10**7), "checkpoint.bin"),
    "a re-encoded checkpoint at another checkpoint's k":
        (lambda mine, other: _meta(mine, k=120), "checkpoint.bin"),
    "a partial cut short":
        (lambda mine, other: _cut(mine), "results.csv.partial"),
    "a partial padded with NUL bytes by truncate":
        (lambda mine, other: _cut(mine, pad=True), "results.csv.partial"),
    "a row of the partial changed": (lambda mine, other: _changed_row(mine),
                                     "results.csv.partial"),
    "an edited baseline":
        (lambda mine, other: (mine / "baseline.csv").write_bytes(
            (mine / "baseline.csv").read_bytes().replace(b"1", b"2", 1)), "baseline.csv"),
    "an edited run.json":
        (lambda mine, other: _edit_run(mine, lambda r: r["scenario"]["plant"].update(
            compressibility=6e-10)), "run.json"),
}


# three cases run locally, all ten in CI (2.5 s each)
@pytest.mark.parametrize("case", [c if i < 3 else pytest.param(c, marks=pytest.mark.long)
                                  for i, c in enumerate(TAMPERED)])
def test_a_resume_of_files_that_do_not_belong_together_touches_nothing(
        runs, tmp_path, fmu_dir, case):
    tamper, blamed = TAMPERED[case]
    folder = tmp_path / "run"
    shutil.copytree(runs / "mine", folder)
    tamper(folder, runs / "other")
    before = _files(folder)
    r = cosim_resume(folder, tmp_path, fmu_dir)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert blamed in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert _files(folder) == before  # nothing renamed, cut or written


@pytest.mark.long  # over 4 s: runs in CI; pytest -m 'not long' stays under 3 min
def test_a_received_folder_runs_on_the_users_own_fmus(runs, tmp_path, fmu_dir):
    """run.json names the sender's FMU folder, here one whose FMUs are not FMUs at all;
    the resume takes the run's FMUs from the user's folder and completes the run."""
    folder = tmp_path / "received"
    shutil.copytree(runs / "mine", folder)
    theirs = tmp_path / "their-fmus"
    theirs.mkdir()
    for name in ("ReservoirPlant.fmu", "SuperTwistingController.fmu"):
        (theirs / name).write_bytes(b"not an FMU")
    _edit_run(folder, lambda r: r.update(fmu_dir=str(theirs)))
    r = cosim_resume(folder, tmp_path, fmu_dir)
    assert r.returncode == 0, r.stderr
    assert (folder / "results.csv").read_bytes() == \
        (runs / "reference" / "results.csv").read_bytes()
    assert _summary(folder) == _summary(runs / "reference")


def _with_run_id(run):
    if "run_id" in run:  # a consistent record, as a newer writer would leave it
        from cosim.engine.checkpoint import run_id
        run["run_id"] = run_id(run)


@pytest.mark.parametrize("edit, named", [
    (lambda r: [r.pop(k) for k in list(r) if k != "scenario"], "run.json"),
    (lambda r: (r["scenario"]["plant"].update(diffusivity="fast"), _with_run_id(r)),
     "run.json: plant.diffusivity"),
    (lambda r: (r["scenario"].update(record_every=0), _with_run_id(r)),
     "run.json: record_every"),
    (lambda r: (r["scenario"].pop("start_date"), _with_run_id(r)), "run.json"),
])
def test_a_bad_run_record_is_one_line_naming_run_json(runs, tmp_path, fmu_dir, edit, named):
    folder = tmp_path / "run"
    shutil.copytree(runs / "mine", folder)
    _edit_run(folder, edit)
    before = _files(folder)
    r = cosim_resume(folder, tmp_path, fmu_dir)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert named in r.stderr and ".toml" not in r.stderr, r.stderr
    assert _files(folder) == before


def test_the_fmus_identity_is_their_sources_not_the_interpreter(monkeypatch, fmu_dir):
    """A rebuild in another environment must not block a resume: the FMU's bytes and
    build fingerprint name the interpreter, its identity does not; its C layer's source
    is part of it."""
    import fmi_facade.build as build
    from cosim.engine.fmus import source_identity, sources_digest
    from plant_fmu.build import PACKAGES
    here = (build.fingerprint(PACKAGES, "ReservoirPlant"), source_identity("ReservoirPlant"))
    monkeypatch.setattr(build, "interpreter_identity", lambda: "/elsewhere/venv/bin/python")
    there = (build.fingerprint(PACKAGES, "ReservoirPlant"), source_identity("ReservoirPlant"))
    assert here[0] != there[0] and here[1] == there[1]
    assert "cosim_fmi2.c" in {f.name for f in build.source_files(PACKAGES)}
    assert sources_digest(PACKAGES, "ReservoirPlant") == here[1]
