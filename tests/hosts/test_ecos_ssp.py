"""The closed loop as an SSP, run end to end by a real non-Python host: the ``ecos``
command-line tool of the PyPI package ecospy (0.7.2, which needs Debian's libtbb12;
``.ci/run`` installs it). Its results must match our fmpy master's for the same
scenario, step and ordering (Jacobi, as SSP hosts step).

Tolerance: ecos writes its CSV with std::to_string, six decimals, so the match is to
5e-7 in the printed unit (Pa, m^3/s, events); rates in 1/s (~3e-8) print as 0 and are
not compared."""
from __future__ import annotations

import csv
import os
import shutil
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cosim.engine.simulation import simulate
from cosim.scenarios.reader import load_scenario
from cosim.engine.ssp import PARAMETER_SET, write_ssp

VARIABLES = {"plant": ["y_u[1]", "y_u[5]", "u_mean", "events"],
             "controller": ["Q[1]", "Q[14]", "Q[29]", "sigma[1]", "demand_residual[1]"]}


@pytest.fixture(scope="module")
def ecos(tmp_path_factory):
    import ecospy
    binary = Path(ecospy.__file__).parent / "binaries" / "ecos"
    exe = tmp_path_factory.mktemp("ecos") / "ecos"
    shutil.copy(binary, exe)  # the wheel does not mark it executable
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    probe = subprocess.run([str(exe), "--version"], capture_output=True, text=True)
    assert probe.returncode == 0, f"ecos does not start (libtbb12 missing?): {probe.stderr}"
    return exe


def _csv_config(path: Path) -> Path:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ecos:CsvConfig xmlns:ecos="http://github.com/Ecos-platform/ecos">',
             "  <ecos:components>"]
    for instance, names in VARIABLES.items():
        lines.append(f'    <ecos:component name="{instance}">')
        lines += [f'      <ecos:variable name="{n}"/>' for n in names]
        lines.append("    </ecos:component>")
    lines += ["  </ecos:components>", "</ecos:CsvConfig>"]
    path.write_text("\n".join(lines) + "\n")
    return path


def with_feedforward(tmp_path: Path, days: int):
    """scenario-1 with a feedforward schedule from a file: a well pattern that changes
    every step (only its part with W Q_ff = 0 reaches the wells)."""
    k = np.arange(days)[:, None]
    Q = 0.3 * np.sin(0.1 * k + np.arange(1, 30)[None, :])
    lines = ["time," + ",".join(f"Q[{j + 1}]" for j in range(29)), "s" + ",m3/s" * 29]
    lines += [",".join(map(repr, [86400.0 * i, *row])) for i, row in enumerate(Q.tolist())]
    (tmp_path / "schedule.csv").write_text("\n".join(lines) + "\n")
    base = Path(load_scenario("scenario-1").source).read_text()
    toml = base.replace("[weights]", "[feedforward]\nschedule = \"schedule.csv\"\n\n[weights]")
    (tmp_path / "feedforward.toml").write_text(toml.replace(
        'name = "scenario-1"', 'name = "feedforward"'))
    return load_scenario(tmp_path / "feedforward.toml")


@pytest.mark.parametrize("name", ["scenario-1", pytest.param("feedforward", marks=pytest.mark.long),
                                  pytest.param("scenario-2", marks=pytest.mark.long)])
def test_ecos_runs_the_ssp_and_matches_the_fmpy_master(ecos, name, fmu_dir, tmp_path):
    s = with_feedforward(tmp_path, 91) if name == "feedforward" else load_scenario(name)
    s = s.with_options(duration=90 * 86400.0, ordering="jacobi")
    ssp = tmp_path / f"{name}.ssp"
    exp = write_ssp(s, ssp, fmu_dir)
    assert exp["steps"] >= 10  # ecos 0.7.2 divides by zero below 10 steps
    run = subprocess.run([str(ecos), "simulate", "--path", str(ssp), "--stopTime",
                          repr(exp["stop"]), "--stepSize", repr(exp["step"]),
                          "--parameterSet", PARAMETER_SET, "--csvConfig",
                          str(_csv_config(tmp_path / "csv.xml")), "-l", "warn"],
                         # one BLAS thread, as in simulate(): a threaded matvec sums in
                         # another order, and differs from ours by ~1e-13 relative
                         cwd=tmp_path, env={"PATH": os.defpath, "OPENBLAS_NUM_THREADS": "1"},
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    rows = list(csv.reader(open(tmp_path / f"{name}.csv"), skipinitialspace=True))
    col = {h: i for i, h in enumerate(rows[0])}
    theirs = np.array([[float(x) for x in r] for r in rows[1:]])
    r = simulate(s, fmus=fmu_dir)
    names, ours = r.table.names, r.table.rows
    assert len(theirs) == len(ours) == exp["steps"] + 1
    assert np.allclose(theirs[:, col["time"]], ours[:, 0])
    for instance, variables in VARIABLES.items():
        for v in variables:
            a = theirs[:, col[f"{instance}::{v}[REAL]"]]
            b = ours[:, names.index(f"{instance}.{v}")]
            # ecos's CSV has 6 decimals; beyond them, a few ulps of reassociation (the
            # dense plant map's matvec in ecos's process). sigma = y - r inherits the
            # absolute error of the pressures (~20 MPa) it is the difference of.
            scale = ours[:, names.index("plant.y_u[1]")] if v.startswith("sigma") else b
            tol = 5.01e-7 + 1e-13 * np.abs(scale)
            assert np.all(np.abs(a - b) <= tol), (instance, v, np.max(np.abs(a - b)))


@pytest.mark.parametrize("name", ["scenario-1", pytest.param("scenario-1-feasible",
                                                            marks=pytest.mark.long)])
def test_fmpy_reads_the_ssp(name, fmu_dir, tmp_path):
    """The feasible scenarios name their own geometry, whose FMUs (and the spun-up state
    the plant reads) are their own: the SSP failed on them after its spin-up."""
    from fmpy.ssp.ssd import read_ssd

    from cosim.engine.closed_loop import prepare
    s = load_scenario(name).with_options(duration=30 * 86400.0)
    write_ssp(s, tmp_path / "s.ssp", fmu_dir)
    ssd = read_ssd(str(tmp_path / "s.ssp"))
    assert [c.name for c in ssd.system.elements] == ["plant", "controller", "signals"]
    # y_u, y_R, Q, and the signals: r_u, r_R, D[1..2] and Q_ff[1..n]
    regions = prepare(s).regions
    m_u, n = regions.m - 1, regions.n
    assert len(ssd.system.connections) == m_u + 1 + n + (m_u + 1 + 2) + n
