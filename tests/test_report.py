"""The new commands of issue 12 as a user runs them: the Sum Q against D warning of
``cosim run``, ``cosim study rate-limit`` on Dask and ``cosim report``."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest


def cosim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=900)


@pytest.mark.parametrize("command", [["study", "rate-limit"], ["report"]])
def test_help(command):
    r = cosim(*command, "--help")
    assert r.returncode == 0 and "usage: cosim" in r.stdout


@pytest.mark.long  # 16 s on 2 cores: CI runs it, -m 'not long' skips it
def test_run_warns_when_the_wells_do_not_deliver_the_demand(tmp_path, fmu_dir):
    # scenario 1 (W != 1): from R = R* the wells inject in total while the demand extracts
    r = cosim("run", "scenario-1", "--stop", "6mo", "--quiet", "--no-plots", "--out",
              str(tmp_path / "s1"), "--fmus", str(fmu_dir))
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "s1" / "summary.json").read_text())
    off = abs(s["physical_total_Mm3"] - s["demand_volume_Mm3"]) > 0.1 * abs(s["demand_volume_Mm3"])
    assert off and "warning: the wells moved" in r.stderr
    assert "events by region:" in r.stdout and "SR-region rate x time" in r.stdout
    # W = 1: no warning
    r = cosim("run", "scenario-2-feasible", "--stop", "60d", "--quiet", "--no-plots", "--out",
              str(tmp_path / "f2"), "--fmus", str(fmu_dir))
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr


@pytest.mark.long
def test_rate_limit_study_runs_on_dask(tmp_path, fmu_dir):
    out = tmp_path / "st"
    r = cosim("study", "rate-limit", "scenario-1-feasible", "--stop", "90d", "--limits",
              "0.001,1", "--workers", "2", "--out", str(out), "--fmus", str(fmu_dir))
    assert r.returncode == 0, r.stderr
    st = json.loads((out / "study.json").read_text())
    low, high = st["points"]
    # 0.001 m3/s x 29 wells cannot deliver the demand (up to 0.28 m3/s in these 90 days):
    # the law delivers the nearest demand the box allows and the gap is reported
    assert not low["error"] and not high["error"]
    assert low["well_rate_max_m3_per_s"] <= 0.001 * (1 + 1e-12)
    assert low["balance_gap_Mm3"] > 1.0  # Mm3 of demand not delivered, reported
    assert high["well_rate_max_m3_per_s"] <= 1.0 + 1e-9
    assert abs(high["balance_gap_Mm3"]) < 1e-9  # W = 1 kept under the limit
    assert (out / "rate-limit.png").stat().st_size > 10_000
    ref = st["reference"]  # the paper-literal run, in the printout as in the figure
    assert f"reference, scenario-1 without a limit: {ref['events']:8.1f} events" in r.stdout


@pytest.mark.long
def test_report_writes_the_table_and_the_figures(tmp_path, fmu_dir):
    out = tmp_path / "report"
    r = cosim("report", "--out", str(out), "--no-study", "--levels", "0-1", "--quiet",
              "--fmus", str(fmu_dir))
    assert r.returncode == 0, r.stderr
    text = (out / "report.md").read_text()
    assert "| quantity | paper |" in text and "## Cost of each part" in text
    for png in ("fig-uvalidation", "fig-validation", "fig-enormT", "fig-enormT-feasible",
                "fig-convergence"):
        assert (out / f"{png}.png").stat().st_size > 10_000
    n = json.loads((out / "numbers.json").read_text())
    for name, s in n["runs"].items():  # the physics, not the printed numbers
        assert sum(s["events_by_region"].values()) == pytest.approx(s["events"], rel=1e-9)
    for name in ("scenario-1-feasible", "scenario-2-feasible"):
        s = n["runs"][name]
        assert s["physical_total_Mm3"] == pytest.approx(s["demand_volume_Mm3"], rel=1e-9)
