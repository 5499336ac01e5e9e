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


@pytest.mark.long  # over 5 s: runs in CI; pytest -m 'not long' stays under 3 min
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


SECRET = "root:x:0:0:s3cret-token:/root:/bin/bash\nalice:x:1000:1000:hunter2-token:/home/alice\n"


@pytest.mark.parametrize("field,content", [
    ("production", SECRET),  # a CSV row that does not parse was quoted whole
    ("production", "year,bcm\n1963,s3cret-token\n"),
    ("production", b"\x89s3cret-token\xff\xfe"),  # not UTF-8: the codec quoted the byte
    ("geometry", b"\xffs3cret-token"),
    ("geometry", "s3cret-token = 1\ns3cret-token = 2\n"),  # tomllib names the key
    ("geometry", "[s3cret-token]\n[s3cret-token]\n"),
    ("scenario", "a = \"\x07s3cret-token\"\n"),
])
def test_a_file_that_does_not_parse_is_not_quoted(tmp_path, field, content):
    """Any file the user can read may be named (production = "/etc/passwd"): the error
    names it and where it stops parsing, and quotes nothing of it."""
    secret = tmp_path / "secret"
    (secret.write_bytes if isinstance(content, bytes) else secret.write_text)(content)
    if field == "scenario":
        r = cosim("run", "secret", "--no-plots", "--quiet", cwd=tmp_path)
    else:
        (tmp_path / "mine.toml").write_text(BASE.replace("{extra}", f'{field} = "secret"'))
        r = cosim("run", "mine.toml", "--no-plots", "--quiet", cwd=tmp_path)
    _one_line(r, "secret: ")
    for token in ("s3cret", "hunter2", "root:x", "\\x", "0x89", "0xff"):
        assert token not in r.stderr, r.stderr
    if field != "scenario":
        assert f"mine.toml: {field}: " in r.stderr, r.stderr


def _geometry(edit: tuple[str, str]) -> str:
    from reservoir.geometry import DEFAULT_GEOMETRY
    text = DEFAULT_GEOMETRY.read_text()
    assert edit[0] in text
    return text.replace(*edit)


@pytest.mark.parametrize("extra,files,args,fragments", [
    # each of these failed inside the run, naming neither the file nor the field
    ("", {}, ["--step", "1s", "--stop", "31y"],  # "Unable to allocate 272. GiB"
     ["command line: duration/step: ", "communication steps; a run has at most"]),
    ("", {}, ["--step", "1e-300"],  # "Maximum allowed size exceeded"
     ["command line: duration/step: "]),
    ("", {}, ["--record-every", "99999999999999999999"],  # "Python int too large ..."
     ["command line: record_every: must be a positive integer"]),
    ("", {}, ["--set", "controller.l=99999999999999999999999"],  # "ufunc 'isfinite' ..."
     ["l must lie in [-1, 0]"]),
    ("start = 1900-01-01", {}, [],  # fmi2DoStep: communication step size -2.2e9 ...
     ["mine.toml: start: 1900-01-01 is before the production data"]),
    ('geometry = "geo.toml"', {"geo.toml": ("floor = 0.05", 'floor = "x"')}, [],
     ["mine.toml: geometry: ", "geo.toml: density: floor: expected a number"]),
    ('geometry = "geo.toml"', {"geo.toml": ("edge_length = 2.14", "edge_length = 1e-300")},
     [], ["geo.toml: mesh: edge_length: ", "nodes in the level-0 mesh"]),
    ('geometry = "geo.toml"', {"geo.toml": ("[mesh]", "[[mesh]]")}, [],
     ["geo.toml: mesh: expected a table"]),
    ('geometry = "geo.toml"', {"geo.toml": ("edge_length = 2.14", "edge_length = 50.0")}, [],
     ["mine.toml: geometry: ", "geo.toml: pressure region 'Ten Boer' contains no mesh"]),
])
def test_inputs_that_failed_inside_the_run_are_one_line_naming_the_field(
        tmp_path, extra, files, args, fragments, fmu_dir, plant_fmu_path, controller_fmu_path):
    text = BASE.replace("{extra}", extra)
    if extra.startswith("start"):
        text = text.replace("start = 1991-12-01\n", "")
    (tmp_path / "mine.toml").write_text(text)
    for name, edit in files.items():
        (tmp_path / name).write_text(_geometry(edit))
    r = cosim("run", "mine.toml", "--no-plots", "--quiet", "--no-build", "--fmus",
              str(fmu_dir), *args, cwd=tmp_path)
    _one_line(r, *fragments)
