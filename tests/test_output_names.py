"""A scenario's ``name`` names its default output folder, results/NAME: a name that is a
path ("/abs/dir", "../../..") wrote and overwrote results outside results/. Such a name
is refused in one line naming the file and the field, before anything is written."""
from __future__ import annotations

import subprocess
import sys

import pytest

from cosim.scenarios.scenario import ScenarioError
from cosim.scenarios.reader import load_scenario

BASE = """
name = {name}
start = 1991-12-01
duration = "30d"
[[demand]]
signal = "history"
scale = -1.0
"""


def _scenario(folder, name: str):
    path = folder / "mine.toml"
    path.write_text(BASE.format(name=name))
    return path


@pytest.mark.parametrize("name", ['"ABS"', '"../../escaped"', '".."', '"a/b"', '""'])
def test_a_name_that_is_a_path_is_refused_and_nothing_is_written(name, tmp_path, fmu_dir,
                                                                 plant_fmu_path,
                                                                 controller_fmu_path):
    work = tmp_path / "deep" / "work"
    work.mkdir(parents=True)
    name = name.replace("ABS", str(tmp_path / "elsewhere"))
    _scenario(work, name)
    before = sorted(p for p in tmp_path.rglob("*"))
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "mine.toml", "--no-build",
                        "--fmus", str(fmu_dir), "--no-plots", "--quiet", "--no-cache"],
                       capture_output=True, text=True, cwd=work, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    line = r.stderr.strip()
    assert line.count("\n") == 0 and "mine.toml: name: " in line, line
    assert sorted(p for p in tmp_path.rglob("*")) == before  # no folder, no file anywhere


@pytest.mark.parametrize("name", ['"."', '"results\\\\..\\\\x"', '"line\\nbreak"',
                                  '"tab\\there"', '"' + "x" * 101 + '"'])
def test_a_name_that_is_not_a_plain_folder_name_is_refused(name, tmp_path):
    with pytest.raises(ScenarioError, match=r"mine\.toml: name: "):
        load_scenario(_scenario(tmp_path, name))


@pytest.mark.parametrize("name", ["my run (v2)", "scenario-1 é", ".hidden", "a..b"])
def test_a_plain_folder_name_is_kept_as_written(name, tmp_path):
    assert load_scenario(_scenario(tmp_path, repr(name).replace("'", '"'))).name == name


def test_a_name_from_python_is_checked_for_the_command_line_folder_too(tmp_path):
    from dataclasses import replace

    from cosim.cli.common import out_folder
    s = replace(load_scenario(_scenario(tmp_path, '"fine"')), name="../outside")

    class Args:
        out = None
    with pytest.raises(ScenarioError, match="name: must be a plain folder name"):
        out_folder(Args, s, "-sweep")
