"""The master through both FMUs: wiring checks, orderings, time grid, demand residual,
mass balance of the closed loop, recorder, and clean failure."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cosim.engine import closed_loop
from cosim.engine.connections import Connection, WiringError
from cosim.engine.fmu_instance import FmuCallError, FmuInstance
from cosim.engine.master import Master
from cosim.engine.simulation import simulate
from reservoir.units import SECONDS_PER_YEAR

M_U, N_WELLS = 5, 29


@pytest.fixture
def instances(plant_fmu_path, controller_fmu_path):
    with FmuInstance(plant_fmu_path, "plant") as p, FmuInstance(controller_fmu_path, "controller") as c:
        yield {"plant": p, "controller": c}


@pytest.mark.parametrize("bad,message", [
    (Connection("plant.y_u[9]", "controller.y_u[1]"), "plant has no variable 'y_u[9]'"),
    (Connection("plant.u_mean", "controller.y_R[1]"), "unit Pa does not match 1/s"),
    (Connection("controller.y_u[1]", "plant.Q[1]"), "a source must be an output"),
    (Connection("plant.y_R[1]", "plant.events"), "a target must be an input"),
    (Connection("pump.rate", "plant.Q[1]"), "no instance 'pump'"),
    (Connection("plant.y_u[1]", "controller.r_u[1]"), "controller.r_u[1]: fed twice"),
])
def test_wiring_errors_name_the_problem(instances, bad, message):
    good = closed_loop.connections(M_U, N_WELLS)
    with pytest.raises(WiringError, match=message.replace("[", r"\[").replace("]", r"\]")):
        Master(instances, good + [bad], closed_loop.external_inputs(M_U))


def _rows(scenario, fmu_dir, out):
    r = simulate(scenario, fmus=fmu_dir)
    rows, col = r.table.rows, r.table.index
    pick = lambda prefix, n: r.table.columns([f"{prefix}[{i + 1}]" for i in range(n)])
    return r.summary, col, rows, pick


def test_gauss_seidel_measures_at_the_new_point_and_jacobi_one_step_late(short_scenario, fmu_dir,
                                                                          tmp_path):
    """sigma_k is built from y(t_k) under Gauss-Seidel and from y(t_k-1) under Jacobi."""
    for ordering, lag in (("gauss-seidel", 0), ("jacobi", 1)):
        _, col, rows, pick = _rows(short_scenario.with_options(ordering=ordering), fmu_dir,
                                   tmp_path / ordering)
        sigma_u, y_u, r_u = pick("controller.sigma", M_U), pick("plant.y_u", M_U), \
            pick("controller.r_u", M_U)
        k = np.arange(lag + 1, len(rows))
        assert np.allclose(sigma_u[k], y_u[k - lag] - r_u[k], rtol=0, atol=1e-6)
        if lag:
            assert not np.allclose(sigma_u[k], y_u[k] - r_u[k], rtol=0, atol=1e-6)


def test_grid_demand_and_mass_balance(short_scenario, fmu_dir, tmp_path):
    """t_k = k H exactly; W Q_k = D_k to round-off at every step; and the reservoir keeps
    its mass: beta h A (u_mean(t_n) - u_mean(t_0)) = sum_k sum_j Q_kj H."""
    summary, col, rows, pick = _rows(short_scenario, fmu_dir, tmp_path)
    H = short_scenario.step
    assert np.array_equal(rows[:, 0], H * np.arange(len(rows)))
    Q, D = pick("controller.Q", N_WELLS), rows[:, col["controller.D[1]"]]
    W = np.array(summary["weights"])
    assert np.max(np.abs(Q @ W[0] - D)) <= 1e-12 * np.max(np.abs(D))
    assert summary["demand_residual_max_relative"] <= 1e-12
    setup = closed_loop.prepare(short_scenario)
    p = setup.plant_params
    storage = p.compressibility * p.thickness * closed_loop.output_regions().area.sum()
    u = rows[:, col["plant.u_mean"]]
    injected = Q[:-1].sum() * H
    assert storage * (u[-1] - u[0]) == pytest.approx(injected, rel=1e-9)
    gap = (Q[:-1].sum(axis=1) - rows[:-1, col["controller.D[1]"]]).sum() * H
    assert summary["balance_gap_Mm3"] == pytest.approx(gap / 1e6, rel=1e-9)


def test_record_every_keeps_the_grid_and_the_last_point(short_scenario, fmu_dir, tmp_path):
    _, col, rows, _ = _rows(short_scenario.with_options(record_every=30), fmu_dir, tmp_path)
    H, n = short_scenario.step, short_scenario.n_steps
    expected = sorted(set(range(0, n + 1, 30)) | {n})
    assert np.array_equal(rows[:, 0], H * np.array(expected))


def test_observers_get_every_row_once_in_bounded_memory():
    """Rows reach step observers one by one and block observers in chunks of a fixed
    size: the buffer does not grow with the run, and no row is lost or repeated."""
    from cosim.results.observers import Dispatch, Observer, RunInfo

    class Both(Observer):
        steps, blocks = [], []

        def on_step(self, k, t, row):
            self.steps.append((k, t, row[1]))

        def on_block(self, k0, rows):
            self.blocks.append((k0, rows[:, 1].copy()))
    both = Both()
    n = 10_000
    d = Dispatch([both], RunInfo(["time", "x"], ["s", "1"], 5.0, n), chunk=64)
    d.start()
    for k in range(n + 1):
        d.row()[:] = (k, 2.0 * k)
        d.emit(k, 5.0 + k)
    d.end(completed=True)
    assert d.buffer.shape == (64, 2)
    assert [s[0] for s in both.steps] == list(range(n + 1))
    assert all(t == 5.0 + k and x == 2.0 * k for k, t, x in both.steps)
    assert [k0 for k0, _ in both.blocks] == list(range(0, n + 1, 64))
    assert np.array_equal(np.concatenate([x for _, x in both.blocks]), 2.0 * np.arange(n + 1))


def test_state_observer_sees_every_row_before_its_state_call():
    from cosim.results.observers import Dispatch, Observer, RunInfo

    class Saver(Observer):
        state_every = 7
        seen, calls = 0, []

        def on_block(self, k0, rows):
            self.seen = k0 + len(rows)

        def on_state(self, k, master):
            self.calls.append((k, self.seen))
    s = Saver()
    d = Dispatch([s], RunInfo(["time"], ["s"], 0.0, 30), chunk=5)
    d.start()
    for k in range(31):
        d.emit(k, float(k))
    d.end(completed=True)
    assert s.calls == [(7, 8), (14, 15), (21, 22), (28, 29)]


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_failing_step_stops_the_run_and_leaves_no_results(short_scenario, fmu_dir, tmp_path):
    """A demand of 1e306 m3/s makes the plant's step non-finite: the plant refuses it
    (fmi2Error), the master raises with the FMU's reason, and no results file is left."""
    from cosim.scenarios.scenario import DemandRow
    s = replace(short_scenario, demand=(DemandRow("constant", value=1e306),),
                pressure=replace(short_scenario.pressure, target="initial-mean"))
    from cosim.engine.folder import run_into
    with pytest.raises(FmuCallError, match="non-finite"):
        run_into(s, tmp_path, fmu_dir)
    assert not (tmp_path / "results.csv").exists()
    assert not (tmp_path / "results.csv.partial").exists()


def test_short_history_matches_the_pure_model(fmu_dir, tmp_path):
    from cosim.scenarios.reader import load_scenario
    from plant_fmu.model import ReservoirModel
    from plant_fmu.uncontrolled import run_history
    s = load_scenario("history").with_options(duration=3 * SECONDS_PER_YEAR, step=10 * 86400.0)
    r = simulate(s, fmus=fmu_dir)
    summary, rows = r.summary, r.table.rows
    pure = run_history(ReservoirModel(), step=10 * 86400.0, stop=s.start + rows[-1, 0])
    assert rows[-1, 1:] == pytest.approx(list(pure.outputs[-1]), rel=1e-12)
    assert summary["steps"] == len(rows) - 1
