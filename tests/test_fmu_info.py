"""``cosim info``: an FMU's variables as its modelDescription declares them (read here
with fmpy, independently), and for ours its identity, stepping path and the interpreter
its C layer's own search picks, with each candidate's verdict."""
from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy

from cosim.engine.fmu_info import Search, layer_search, variable_rows
from cosim.engine.fmus import fmu_identity


def info(*args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", "info", *args],
                          capture_output=True, text=True)


def test_info_lists_the_matching_variables_as_declared(controller_fmu_path):
    path = controller_fmu_path
    done = info(str(path), "K1*", "l")
    assert done.returncode == 0, done.stderr
    rows = {line.split()[0]: line.split() for line in done.stdout.splitlines()
            if line and not line.startswith(" ")}
    declared = {v.name: v for v in fmpy.read_model_description(str(path)).modelVariables}
    names = [n for n in declared if n.startswith("K1") or n == "l"]
    assert sorted(set(rows) - {"name", str(path)}) == sorted(names)
    for n in names:
        v = declared[n]
        assert rows[n][1:8] == [v.causality, v.variability, v.type, v.unit, str(v.start),
                                str(v.min), str(v.max)]
    assert f"identity       {fmu_identity(path, 'SuperTwistingController')}" in done.stdout
    assert "stepping path  C kernels" in done.stdout
    assert "probe          C kernel (a probe of two steps: 2 of 2 in C)" in done.stdout
    assert f"{len(declared)} (" in done.stdout and f"{len(names)} match K1* l" in done.stdout
    # built here, by this interpreter: python.txt's build line names it, and it qualifies
    lines = done.stdout.splitlines()
    assert f"  interpreter    in a Python host (fmpy, cosim run): the running one, " \
           f"{sys.executable} " in done.stdout
    picked = [line.split() for line in lines if line.endswith("<- picked")]
    assert len(picked) == 1 and picked[0][:3] == ["build", sys.executable, "ok"], picked


def test_an_index_in_brackets_is_literal_as_in_outputs(controller_fmu_path):
    # fnmatch alone read K1[1] as K1 and a class of "1": it matched K11, never K1[1]
    description = fmpy.read_model_description(str(controller_fmu_path))
    assert [r[0] for r in variable_rows(description, ["K1[1]"])] == ["K1[1]"]
    assert [r[0] for r in variable_rows(description, ["K1[2]", "K1[1]"])] == ["K1[1]", "K1[2]"]


def test_info_of_the_plant_by_name_without_the_probe(fmu_dir):
    done = info("plant", "--fmus", str(fmu_dir), "--no-probe")
    assert done.returncode == 0, done.stderr
    assert not any(line.startswith("  probe ") for line in done.stdout.splitlines())
    assert "stepping path  C kernels" in done.stdout
    assert "elsewhere: not searched (--no-probe" in done.stdout  # no candidate was run
    assert "Q[29]" in done.stdout and "events_region[6]" in done.stdout


def test_info_of_what_is_no_fmu_is_one_line(tmp_path):
    bad = tmp_path / "x.fmu"
    bad.write_text("hello")
    for path, says in ((bad, "not an FMU"), (tmp_path / "none.fmu", "no such FMU")):
        done = info(str(path))
        assert done.returncode == 1 and done.stderr.count("\n") == 1 and says in done.stderr


def _copy(fmu: Path, out: Path, change) -> Path:
    """``fmu`` rewritten as ``out``, each entry through ``change(name, data)``, which
    returns the entries to write in its place ({name: data})."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for name in src.namelist():
            for n, data in change(name, src.read(name)).items():
                dst.writestr(n, data)
    return out


def _executable(path: Path, text: str, mode: int = 0o755) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(mode)
    return path


def test_the_layer_search_gives_each_candidate_a_verdict_and_picks_the_first_good(
        controller_fmu_path, tmp_path, monkeypatch):
    """Through the FMU's own layer (cosim_python_search), with python.txt naming a build
    interpreter that is gone and PATH holding, in order: a python3 that is no Python, a
    python3 in a folder anyone can write to, this environment's, and a second good one."""
    mark = tmp_path / "ran"
    fmu = _copy(controller_fmu_path, tmp_path / "c.fmu", lambda n, d: {n: (
        f"build = {tmp_path}/gone/python3\npython = \n".encode()
        if n == "resources/python.txt" else d)})
    not_python = _executable(tmp_path / "a" / "python3", "#!/bin/sh\necho hello\n")
    open_dir = tmp_path / "b"
    planted = _executable(open_dir / "python3", f"#!/bin/sh\necho ran > {mark}\n"
                                                f"exec {sys.executable} \"$@\"\n")
    open_dir.chmod(0o777)  # no sticky bit: anyone may replace what is in it
    good = Path(sys.executable).parent / "python3"
    also_good = _executable(tmp_path / "d" / "python3",
                            f"#!/bin/sh\nexec {sys.executable} \"$@\"\n")
    monkeypatch.setenv("PATH", ":".join(str(p.parent) for p in (
        not_python, planted, good, also_good)))
    found = layer_search(fmu, "SuperTwistingController")
    assert isinstance(found, Search), found
    order = [path for _, path, _ in found.candidates]
    assert order[:5] == [f"{tmp_path}/gone/python3", str(not_python), str(planted),
                         str(good), str(also_good)], order  # build, then python3 on PATH
    assert {label for label, _, _ in found.candidates[1:]} == {"PATH"}
    verdicts = dict(zip(order, (v for _, _, v in found.candidates)))
    assert verdicts[f"{tmp_path}/gone/python3"] == "does not exist"
    assert "does not run as Python" in verdicts[str(not_python)]
    assert verdicts[str(planted)].startswith("was not run: ") and "writable by every user" \
        in verdicts[str(planted)] and not mark.exists()
    qualifying = [i for i, (_, _, v) in enumerate(found.candidates) if v.startswith("ok ")]
    assert found.picked == qualifying[0] == order.index(str(good))
    assert verdicts[str(also_good)].startswith("ok (libpython ")  # probed after the pick

    monkeypatch.setenv("PATH", str(not_python.parent))
    found = layer_search(fmu, "SuperTwistingController")
    assert found.picked is None and [p for _, p, _ in found.candidates] == [
        f"{tmp_path}/gone/python3", str(not_python)]


def test_an_fmu_without_the_layer_or_with_an_older_one_says_so(controller_fmu_path,
                                                                tmp_path):
    from fmi_facade.native import c_compiler
    identifier = "SuperTwistingController"
    binary = f"binaries/{fmpy.platform}/{identifier}.so"
    bare = _copy(controller_fmu_path, tmp_path / "bare.fmu", lambda n, d: {} if n == binary
                 else {binary: d} if n.endswith("_pythonfmu.so") else {n: d})
    found = layer_search(bare, identifier)
    assert isinstance(found, str) and "no C layer" in found and "Python host only" in found
    old = tmp_path / "old.c"
    old.write_text("int fmi2GetVersion_placeholder(void) { return 2; }\n")
    subprocess.run([c_compiler(), "-shared", "-fPIC", "-o", str(tmp_path / "old.so"),
                    str(old)], check=True)
    older = _copy(controller_fmu_path, tmp_path / "older.fmu", lambda n, d: {
        n: (tmp_path / "old.so").read_bytes() if n == binary else d})
    found = layer_search(older, identifier)
    assert isinstance(found, str) and "predates cosim_python_search" in found
