"""--outputs / simulate(outputs=...): the run records the chosen columns, the metrics
still see every column, and by default the unused demand rows (0 throughout) are not
recorded."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import cosim
from cosim.results.outputs import recorded
from cosim.scenarios.scenario import ScenarioError, scenario_from_json
from cosim.results.table import Table

COLUMNS = ["time", "plant.y_u[1]", "plant.y_u[12]", "controller.Q[1]", "controller.Q[10]",
           "controller.D[1]", "controller.D[2]", "controller.demand_residual[2]"]


def test_patterns_are_globs_with_literal_indices():
    assert recorded(COLUMNS, ["controller.Q[1]"], 1) == [0, 3]  # not a class of "1"
    assert recorded(COLUMNS, ["plant.y_u*", "controller.Q[1*"], 1) == [0, 1, 2, 3, 4]
    assert recorded(COLUMNS, [], 1) == [0, 1, 2, 3, 4, 5]  # the unused row's columns go
    assert recorded(COLUMNS, [], 2) is None
    assert recorded(COLUMNS, ["*"], 1) == list(range(len(COLUMNS)))
    with pytest.raises(ScenarioError, match=r"'plant\.y_x\*' matches no column of the run "
                                            r"\(did you mean plant\.y_u\[1\]"):
        recorded(COLUMNS, ["plant.y_u[1]", "plant.y_x*"], 1)


def test_the_metrics_see_every_column_whatever_is_recorded(short_scenario, fmu_dir):
    full = cosim.simulate(short_scenario, fmus=fmu_dir)
    some = cosim.simulate(short_scenario, fmus=fmu_dir, outputs=["plant.y_u*"])
    assert some.names == ["time"] + [f"plant.y_u[{i + 1}]" for i in range(5)]
    assert some["plant.y_u[3]"].tobytes() == full["plant.y_u[3]"].tobytes()
    wall = [k for k in full.summary if k.startswith("wall_time")]
    drop = lambda s: {k: v for k, v in s.items() if k not in wall}  # noqa: E731
    assert drop(some.summary) == drop(full.summary)
    assert "controller.D[2]" not in full and "controller.demand_residual[2]" not in full
    assert "controller.D[1]" in full
    everything = cosim.simulate(short_scenario, fmus=fmu_dir, outputs=["*"])
    assert not np.any(everything["controller.D[2]"])  # what the default leaves out: zeros
    assert len(everything.names) == len(full.names) + 2


def test_cosim_run_outputs_writes_those_columns_and_the_figures_it_can(fmu_dir, tmp_path):
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--stop", "30d", "--fmus",
                           str(fmu_dir), "--out", str(out), "--outputs", "plant.y_u*",
                           "plant.y_R[1]", "controller.r*", "controller.Q*"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    names = Table.from_csv(out / "results.csv").names
    assert names[0] == "time" and "controller.r_R[1]" in names and "plant.events" not in names
    assert len(names) == 1 + 5 + 1 + 5 + 1 + 29
    assert (out / "outputs.png").exists() and (out / "wells.png").exists()
    assert not (out / "events.png").exists() and not (out / "error_norm.png").exists()


def test_a_scenario_keeps_its_outputs_through_json_and_refuses_a_bad_list(short_scenario):
    s = short_scenario.with_options(outputs=["plant.y_u*"])
    assert scenario_from_json(s.to_json()).outputs == ("plant.y_u*",)
    with pytest.raises(ScenarioError, match="expected a list of names"):
        short_scenario.with_options(outputs="plant.y_u*")
