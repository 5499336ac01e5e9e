"""``cosim info``: an FMU's variables as its modelDescription declares them (read here
with fmpy, independently), and for ours its identity and stepping path."""
from __future__ import annotations

import subprocess
import sys

import fmpy

from cosim.fmus import fmu_identity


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
    assert "probe          C kernel (a probe of one step: 1 of 1 in C)" in done.stdout
    assert f"{len(declared)} (" in done.stdout and f"{len(names)} match K1* l" in done.stdout


def test_info_of_the_plant_by_name_without_the_probe(fmu_dir):
    done = info("plant", "--fmus", str(fmu_dir), "--no-probe")
    assert done.returncode == 0, done.stderr
    assert "probe" not in done.stdout and "stepping path  C kernels" in done.stdout
    assert "Q[29]" in done.stdout and "events_region[6]" in done.stdout


def test_info_of_what_is_no_fmu_is_one_line(tmp_path):
    bad = tmp_path / "x.fmu"
    bad.write_text("hello")
    for path, says in ((bad, "not an FMU"), (tmp_path / "none.fmu", "no such FMU")):
        done = info(str(path))
        assert done.returncode == 1 and done.stderr.count("\n") == 1 and says in done.stderr
