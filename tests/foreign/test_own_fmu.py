"""Your own FMU in the loop (cosim.engine.foreign): a PI controller in C and the same law in a
pythonfmu FMU outside our stack, each closed loop with our plant through ``cosim run``
and ``cosim.simulate()`` and equal to the numpy twin of the law on ReservoirModel; our
controller against a plant that is not ours; and every port that does not fit refused
in one line before any step."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.engine import closed_loop
from cosim.cli.show import builtin_text
from cosim.scenarios.scenario import ScenarioError
from cosim.scenarios.reader import load_scenario
from cosim.results.table import Table
from reservoir.regions import output_regions

from .fmus import c_pi_fmu, pi_reference, python_pi_fmu, tank_plant_fmu

DOCS = Path(__file__).parents[2] / "docs" / "user-guide.md"
MAPPED = "".join(f'"controller.y_u[{i + 1}]" = "p_meas[{i + 1}]"\n' for i in range(5))


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    folder = tmp_path_factory.mktemp("own")
    regions = output_regions()
    return {"folder": folder, "c": c_pi_fmu(folder, regions),
            "python": python_pi_fmu(folder / "python", regions)}


def scenario_file(folder: Path, name: str, fmus: str, connections: str = "",
                  duration: str = "5y", weights: str = "ones") -> Path:
    """Scenario 1 over ``duration`` with W = 1 (the PI splits the demand evenly), and
    the ``[fmus]`` and ``[connections]`` tables given."""
    text = builtin_text("scenario-1")
    text = re.sub(r'(?m)^duration = "31y"', f'duration = "{duration}"', text)
    text = re.sub(r'(?m)^method = "optimised"', f'method = "{weights}"', text)
    text = re.sub(r'(?m)^name = "scenario-1"', f'name = "{name}"', text)
    path = folder / f"{name}.toml"
    path.write_text(text + f"\n[fmus]\n{fmus}\n" + (f"[connections]\n{connections}"
                                                     if connections else ""))
    return path


def assert_equals_the_numpy_law(table, path: Path, round_off: float = 1e-12) -> None:
    """Q and y_u to 1e-9 of the numpy twin fed the run's own references and demand, and
    W Q = D to ``round_off`` (results.csv's 12 digits: each Q within 5e-12 of itself)."""
    setup = closed_loop.prepare(load_scenario(path))
    m_u, n = setup.regions.m - 1, setup.regions.n
    r_u = np.column_stack([table[f"controller.r_u[{i + 1}]"] for i in range(m_u)])
    D = table["controller.D[1]"]
    Q_want, y_want = pi_reference(setup, r_u, D)
    Q = np.column_stack([table[f"controller.Q[{j + 1}]"] for j in range(n)])
    y = np.column_stack([table[f"plant.y_u[{i + 1}]"] for i in range(m_u)])
    assert len(Q) == setup.n_steps + 1
    assert np.max(np.abs(Q - Q_want)) <= 1e-9 * np.max(np.abs(Q_want))
    assert np.max(np.abs(y - y_want)) <= 1e-9 * np.max(np.abs(y_want))
    assert np.max(np.abs(Q.sum(axis=1) - D)) <= round_off * np.max(np.abs(Q).sum(axis=1))


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


@pytest.mark.long  # over 5 s: runs in CI; pytest -m 'not long' stays under 3 min
@pytest.mark.parametrize("which", ["c", "python"])
def test_an_outside_controller_runs_the_loop_as_its_numpy_law(own, fmu_dir, which):
    folder = own["folder"]
    fmu = own[which].relative_to(folder)
    path = scenario_file(folder, f"pi-{which}", f'controller = "{fmu}"',
                         MAPPED if which == "c" else "")
    out = folder / f"out-{which}"
    done = run_cli("run", path, "--out", out, "--no-plots", "--fmus", fmu_dir)
    assert done.returncode == 0, done.stderr
    assert f"not ours: the controller {own[which].name}" in done.stdout
    assert_equals_the_numpy_law(Table.from_csv(out / "results.csv"), path, 1e-11)
    r = cosim.simulate(path, fmus=fmu_dir)
    assert_equals_the_numpy_law(r.table, path)
    s = r.summary
    assert s["fmus_not_ours"] == {"controller": str(own[which])}
    assert s["fmus"]["SuperTwistingController"].startswith("file:")
    assert s["left_out"] == []  # our plant: its spin-up, baseline and map all ran
    assert s["events"] > 0 and s["events_uncontrolled"] > 0 and r.events_map is not None
    assert "controller.sigma[6]" not in r.table  # the outside FMU's own columns only
    assert "controller.D[2]" not in r.table  # unused demand rows it does not have


def test_our_controller_against_a_plant_that_is_not_ours(own, fmu_dir):
    folder = own["folder"]
    regions = output_regions()
    storage, p0, r_star = 5.7e-10 * 100.0, 30e6, 0.99 / (365.25 * 86400)
    tanks = tank_plant_fmu(folder / "tanks", regions, storage, p0, r_star)
    path = scenario_file(folder, "tanks", f'plant = "{tanks.relative_to(folder)}"',
                         duration="1y", weights="optimised")
    r = cosim.simulate(path, fmus=fmu_dir)
    s = r.summary
    assert s["left_out"][:2] == ["spin-up", "uncontrolled baseline"]
    assert s["events"] is None and s["events_uncontrolled"] is None
    assert r.baseline is None and r.events_map is None
    # the tanks as the test integrates them, fed the commands the run recorded
    m_u, H = regions.m - 1, s["step_s"]
    Q = np.column_stack([r[f"controller.Q[{j + 1}]"] for j in range(regions.n)])
    capacity = storage * regions.area[:m_u]
    p = p0 + np.cumsum(np.vstack([np.zeros(m_u), (Q[:-1] @ regions.incidence[:m_u].T)
                                  * H / capacity]), axis=0)
    y = np.column_stack([r[f"plant.y_u[{i + 1}]"] for i in range(m_u)])
    assert np.max(np.abs(y - p)) <= 1e-9 * p0
    # the law tracks the references it was given (the initial mean, no mass balance)
    assert s["pressure_error_max_after_transient_MPa"] < 0.01
    r_u = np.column_stack([r[f"controller.r_u[{i + 1}]"] for i in range(m_u)])
    assert np.allclose(r_u[0], p0) and np.allclose(r_u[-1], p0, rtol=1e-9)


@pytest.mark.parametrize("fmus, connections, says", [
    ("controller = 'PiController.fmu'", "",
     "controller.y_u[1] .. y_u[5] (5 inputs): PiController.fmu has no input 'y_u[1]'; map "
     "it in [connections]"),
    ("controller = 'PiController.fmu'", MAPPED.replace("p_meas[3]", "p_mes[3]"),
     "controller.y_u[3]: PiController.fmu has no input 'p_mes[3]'"),
    ("controller = 'PiController.fmu'", MAPPED.replace('"p_meas[2]"', '"Q[1]"'),
     "controller.y_u[2]: PiController.fmu's Q[1] is an output, the loop needs an input"),
    ("controller = 'PiController.fmu'", MAPPED + '"controller.y_x[9]" = "a"\n',
     "[connections] 'controller.y_x[9]' is not a port of the loop"),
    ("controller = 'PiController.fmu'", '"plant.Q[1]" = "q1"\n' + MAPPED,
     "[connections] 'plant.Q[1]': the plant is ours"),
    ("controller = 'bar/PiController.fmu'", MAPPED,
     "controller.y_u[1]: PiController.fmu's p_meas[1] is in bar, the loop's port in Pa"),
])
def test_a_port_that_does_not_fit_is_one_line_before_any_step(own, fmu_dir, fmus,
                                                              connections, says):
    folder = own["folder"]
    c_pi_fmu(folder / "bar", output_regions(), unit="bar")
    path = scenario_file(folder, "bad", fmus, connections)
    out = folder / "never"
    done = run_cli("run", path, "--out", out, "--fmus", fmu_dir)
    assert done.returncode == 1 and done.stderr.count("\n") == 1, done.stderr
    assert says in done.stderr
    assert not out.exists()
    with pytest.raises(ScenarioError, match=re.escape(says)):
        cosim.simulate(path, fmus=fmu_dir)


def test_checkpoints_and_the_in_process_engine_refuse_an_fmu_not_ours(own, fmu_dir):
    path = scenario_file(own["folder"], "refused", "controller = 'PiController.fmu'", MAPPED)
    done = run_cli("run", path, "--out", own["folder"] / "ck", "--checkpoint-every", "1y",
                   "--fmus", fmu_dir)
    assert done.returncode == 1 and "--checkpoint-every runs our FMUs only" in done.stderr
    with pytest.raises(ValueError, match="in-process engine runs our models only"):
        cosim.simulate(path, engine="inprocess")


def test_the_user_guides_worked_example_runs(own, fmu_dir):
    """The TOML of "Your own FMU in the loop", as printed there, next to the C PI."""
    text = DOCS.read_text()
    section = text[text.index("## Your own FMU in the loop"):]
    example = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    folder = own["folder"]
    (folder / "my-pi.toml").write_text(example)
    done = run_cli("run", "my-pi.toml", "--stop", "1y", "--no-plots", "--fmus", fmu_dir,
                   "--out", folder / "example", cwd=folder)
    assert done.returncode == 0, done.stderr
    assert "not ours: the controller PiController.fmu" in done.stdout


def test_builtin_names_ours_as_without_the_key(tmp_path):
    path = scenario_file(tmp_path, "ours", 'plant = "builtin"\ncontroller = "builtin"')
    assert load_scenario(path).fmus == {}
    with pytest.raises(ScenarioError, match=r'fmus.plant: expected the path of an .fmu file '
                                            r'or "builtin", got 3'):
        load_scenario(scenario_file(tmp_path, "bad", "plant = 3"))
