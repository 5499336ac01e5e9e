"""Scenario files: the built-ins load, and each mistake is one error naming the file and
the field."""
from __future__ import annotations

import pytest

from cosim.engine import closed_loop
from cosim.scenarios.scenario import ScenarioError
from cosim.scenarios.reader import builtin_scenarios, load_scenario

GOOD = """
name = "mine"
start = 1991-12-01
duration = "2y"
# top-level
[[demand]]
signal = "history"
scale = -1.0
"""


def test_builtins_load_with_the_paper_settings():
    assert set(builtin_scenarios()) == {"history", "scenario-1", "scenario-2",
                                        "scenario-1-feasible", "scenario-2-feasible",
                                        "scenario-1-optimal", "scenario-2-optimal",
                                        "scenario-1-feedforward", "scenario-2-feedforward"}
    s1, s2 = load_scenario("scenario-1"), load_scenario(None)
    assert s1 == s2  # the default is scenario-1
    assert s1.start_date.isoformat() == "1991-12-01" and s1.step == 86400.0
    assert s1.n_steps == 11323  # 31 Julian years at 1 day, the last point at or after
    assert [d.scale for d in load_scenario("scenario-2").demand] == [-1.0, 1.36]
    assert load_scenario("scenario-2").demand[1].wells == tuple(range(14, 29))


@pytest.mark.parametrize("text,field", [
    ("name = [", "not valid TOML"),
    (GOOD.replace("# top-level", "colour = 'red'"), "colour: unknown field"),
    (GOOD + "colour = 'red'\n", "demand[1].colour: unknown field"),
    (GOOD.replace('"2y"', '"2 parsecs"'), "duration: invalid duration '2 parsecs'"),
    (GOOD.replace('"2y"', "2"), 'duration: expected a duration string such as "2y"'),
    (GOOD.replace("# top-level", "ordering = 'random'"), "ordering: expected one of"),
    (GOOD.replace("# top-level", "record_every = 0"), "record_every: must be a positive"),
    (GOOD + "[references.pressure]\nvalues = [[nan]]\ntimes = [0]\nprofile = 'series'\n",
     "references.pressure: times and values must be finite"),
    (GOOD.replace("start = 1991-12-01", ""), "start: missing"),
    (GOOD.replace('signal = "history"', 'signal = "wind"'), "demand[1].signal: expected one of"),
    (GOOD + 'wells = "a-b"\n', "demand[1].wells: expected"),
    (GOOD + "[plant]\ndiffusivity = 'fast'\n", "plant.diffusivity: expected a finite number"),
    (GOOD + "[references.pressure]\ntarget = 'somewhere'\n", "references.pressure.target"),
    (GOOD + "[weights]\nmethod = 'given'\nvalues = [[1.0]]\n", None),
])
def test_malformed_files_name_file_and_field(tmp_path, text, field):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    if field is None:  # loads, but W has the wrong shape for the geometry
        with pytest.raises(ScenarioError, match="weights.values: expected 1 rows of 29"):
            closed_loop.prepare(load_scenario(path))
        return
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value).startswith(str(path)) and field in str(err.value)


def test_design_errors_surface_before_any_fmu_is_loaded(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(GOOD + "[weights]\nmethod = 'ones'\n")
    with pytest.raises(ScenarioError, match="B0 W̄ must have full row rank"):
        closed_loop.prepare(load_scenario(path))
    path.write_text(GOOD + 'wells = [1, 31]\n')
    with pytest.raises(ScenarioError, match="demand\\[1\\].wells: well 31 does not exist"):
        closed_loop.prepare(load_scenario(path))


def test_command_line_overrides_are_checked():
    s = load_scenario("scenario-1")
    assert s.with_options(step=3600.0, duration=86400.0).n_steps == 24
    with pytest.raises(ScenarioError, match="command line: step"):
        s.with_options(step=2 * 86400.0, duration=86400.0)
    with pytest.raises(ScenarioError, match="command line: ordering"):
        s.with_options(ordering="sideways")


@pytest.mark.parametrize("options, message", [
    # the Python API and run.json reach with_options with any value: each failed later
    # with a message naming neither the field nor where it came from
    (dict(step=float("nan")), "simulate(): step: expected a positive number of seconds"),
    (dict(duration="5y"), "simulate(): duration: expected a positive number of seconds"),
    (dict(duration=1e300), "simulate(): duration/step: "),
    (dict(step=1.0), "simulate(): duration/step: "),
    (dict(record_every=10**20), "simulate(): record_every: must be a positive integer"),
    (dict(overrides=[("plant", 1)]), "set=: expected a mapping of parameter overrides"),
    (dict(overrides={"plant": [1]}), "set=: 'plant': expected plant or controller"),
    (dict(overrides={"controller": {"l": "x"}}), "set= controller.l='x': expected a finite"),
    (dict(overrides={"controller": {"Q_max": 10**23}}), None),
])
def test_overrides_of_any_type_are_one_error_naming_the_field(options, message):
    s = load_scenario("scenario-1")
    if message is None:  # an integer beyond int64 is taken as the float it is
        assert s.with_options(**options, origin="set=").controller["Q_max"] == 1e23
        return
    with pytest.raises(ScenarioError) as err:
        s.with_options(**options, origin="set=")
    assert message in str(err.value), str(err.value)


@pytest.mark.parametrize("text, field", [
    (GOOD.replace("start = 1991-12-01", "start = 1900-01-01"),
     "start: 1900-01-01 is before the production data's first year, 1963"),
    (GOOD.replace("start = 1991-12-01", "start = 9999-01-01"), "spin_up.step: the spin-up"),
    (GOOD + "[weights]\nmethod = 'given'\nvalues = [[nan]]\n", "weights.values: must be finite"),
    (GOOD.replace("# top-level", 'step = "1s"'), "duration/step: "),
])
def test_inputs_that_failed_inside_the_run_are_refused_by_field(tmp_path, text, field):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ") and field in str(err.value), str(err.value)
