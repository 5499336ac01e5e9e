"""Bad files and mismatches through the command line: one readable error line naming
the file and the field, exit code 1, no traceback (unless --debug)."""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest

from fmi_facade.build import GEOMETRY_ENTRY

BASE = """
name = "mine"
start = 1991-12-01
duration = "30d"
{extra}
[[demand]]
signal = "history"
scale = -1.0
"""


def cosim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def _one_line(r, *fragments):
    assert r.returncode == 1, r.stdout + r.stderr
    line = r.stderr.strip()
    assert line.count("\n") == 0 and "Traceback" not in line, line
    for f in fragments:
        assert f in line, line


@pytest.mark.parametrize("extra,files,fragments", [
    ('step = 30', {}, ["mine.toml", 'step: expected a duration string such as "30y", "30d"']),
    ('transient = 2', {}, ["mine.toml", 'transient: expected a duration string such as "2y"']),
    ('geometry = "geo.toml"', {"geo.toml": "outline = [[0, 0], [1, 0]]\n"},
     ["geo.toml: outline: needs at least 3 vertices"]),
    ('geometry = "nowhere.toml"', {}, ["mine.toml: geometry: no such file 'nowhere.toml'"]),
    ('production = "prod.csv"', {"prod.csv": "year,bcm\n1963,1.0\n1964,lots\n"},
     ["prod.csv: data row 3: expected 'year,bcm_per_year'"]),
    ('production = "prod.csv"', {"prod.csv": "1963,1.0\n1965,2.0\n"},
     ["prod.csv: year 1965: years must be consecutive"]),
])
def test_bad_scenario_inputs(tmp_path, extra, files, fragments):
    (tmp_path / "mine.toml").write_text(BASE.replace("{extra}", extra))
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    _one_line(cosim("run", "mine.toml", "--no-plots", "--quiet", cwd=tmp_path), *fragments)


def test_missing_fmu(tmp_path):
    (tmp_path / "empty").mkdir()
    _one_line(cosim("run", "--no-build", "--fmus", "empty", "--stop", "30d", cwd=tmp_path),
              "empty/ReservoirPlant.fmu: no such FMU")


def test_fmus_built_for_another_geometry(tmp_path, plant_fmu_path, controller_fmu_path):
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    shutil.copy(controller_fmu_path, fmus)
    with zipfile.ZipFile(plant_fmu_path) as src, \
            zipfile.ZipFile(fmus / plant_fmu_path.name, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            dst.writestr(item, b"0" * 64 + b"\n" if item.filename == GEOMETRY_ENTRY else data)
    _one_line(cosim("run", "--no-build", "--fmus", "fmus", "--stop", "30d", cwd=tmp_path),
              "fmus/ReservoirPlant.fmu: built for geometry sha256 000000000000")
    r = cosim("--debug", "run", "--no-build", "--fmus", "fmus", "--stop", "30d", cwd=tmp_path)
    assert r.returncode != 0 and "Traceback" in r.stderr
