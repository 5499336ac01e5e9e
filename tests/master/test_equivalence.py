"""The FMI boundary adds no error: the co-simulation through both FMUs equals the
in-process loop of the same pure classes, on the same samples, to 1e-10."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cosim.simulation import simulate


def _run(scenario, fmu_dir, out, engine):
    r = simulate(scenario, fmus=fmu_dir, engine=engine)
    return r.summary, r.table.names, r.table.units, r.table.rows


def _assert_equal_runs(a, b):
    (_, names_a, units_a, rows_a), (_, names_b, units_b, rows_b) = a, b
    assert names_a == names_b and units_a == units_b
    scale = np.maximum(np.abs(rows_b).max(axis=0), 1e-300)
    assert np.max(np.abs(rows_a - rows_b) / scale) <= 1e-10


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_fmu_master_equals_in_process_loop(short_scenario, fmu_dir, tmp_path, ordering,
                                           plant_fmu_path, controller_fmu_path):
    s = short_scenario.with_options(ordering=ordering)
    fmu = _run(s, fmu_dir, tmp_path / "fmu", "fmu")
    pure = _run(s, fmu_dir, tmp_path / "pure", "inprocess")
    _assert_equal_runs(fmu, pure)
    assert fmu[0]["events"] == pytest.approx(pure[0]["events"], rel=1e-12)


def test_two_demand_rows_equal_in_process(fmu_dir, tmp_path, plant_fmu_path,
                                          controller_fmu_path):
    from cosim.scenario import load_scenario
    s = load_scenario("scenario-2").with_options(duration=180 * 86400.0, step=6 * 3600.0)
    s = replace(s, spin_up_step=60 * 86400.0, transient=30 * 86400.0)
    fmu = _run(s, fmu_dir, tmp_path / "fmu", "fmu")
    pure = _run(s, fmu_dir, tmp_path / "pure", "inprocess")
    _assert_equal_runs(fmu, pure)
    assert fmu[0]["demand_rows"] == 2


def test_restored_spin_up_state_is_the_plant_state_at_t0(short_scenario, fmu_dir, tmp_path,
                                                         plant_fmu_path):
    """The plant restored from the serialised spin-up state reports, at t0, exactly the
    outputs of the pure model stepped through the same spin-up."""
    from threadpoolctl import threadpool_limits

    from cosim import closed_loop
    from cosim.spinup import spin_up_pure
    summary, names, _, rows = _run(short_scenario, fmu_dir, tmp_path / "fmu", "fmu")
    # simulate() runs on one BLAS thread; a threaded matvec sums in another order
    with threadpool_limits(limits=1, user_api="blas"):
        pure = spin_up_pure(closed_loop.prepare(short_scenario), baseline=False)
    first = [rows[0, names.index(f"plant.{n}")] for n in pure.outputs_t0]
    assert first == list(pure.outputs_t0.values())
    assert summary["steps"] == 365
