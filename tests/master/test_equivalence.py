"""The FMI boundary adds no error beyond round-off: the co-simulation through both FMUs
(stepped by their C kernels) equals the in-process loop of the pure numpy classes, on
the same samples, to 1e-10 of each column."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cosim.engine.simulation import simulate
from tests.columns import assert_columns_close


def _run(scenario, fmu_dir, out, engine):
    r = simulate(scenario, fmus=fmu_dir, engine=engine)
    return r.summary, r.table.names, r.table.units, r.table.rows


def _assert_equal_runs(a, b):
    (_, names_a, units_a, rows_a), (_, names_b, units_b, rows_b) = a, b
    assert names_a == names_b and units_a == units_b
    assert_columns_close(names_a, rows_a, rows_b, 1e-10)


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
    from cosim.scenarios.reader import load_scenario
    s = load_scenario("scenario-2").with_options(duration=180 * 86400.0, step=6 * 3600.0)
    s = replace(s, spin_up_step=60 * 86400.0, transient=30 * 86400.0)
    fmu = _run(s, fmu_dir, tmp_path / "fmu", "fmu")
    pure = _run(s, fmu_dir, tmp_path / "pure", "inprocess")
    _assert_equal_runs(fmu, pure)
    assert fmu[0]["demand_rows"] == 2


def test_restored_spin_up_state_is_the_plant_state_at_t0(short_scenario, fmu_dir, tmp_path,
                                                         plant_fmu_path):
    """The plant restored from the serialised spin-up state reports, at t0, exactly the
    outputs the FMU had at the end of its spin-up, and those of the pure model stepped
    through the same spin-up to round-off (the FMU steps with its C kernel)."""
    from threadpoolctl import threadpool_limits

    from cosim.engine import closed_loop
    from cosim.engine.spinup import spin_up_fmu, spin_up_pure
    summary, names, _, rows = _run(short_scenario, fmu_dir, tmp_path / "fmu", "fmu")
    setup = closed_loop.prepare(short_scenario)
    fmu = spin_up_fmu(plant_fmu_path, setup, baseline=False)
    # simulate() runs on one BLAS thread; a threaded matvec sums in another order
    with threadpool_limits(limits=1, user_api="blas"):
        pure = spin_up_pure(setup, baseline=False)
    first = [rows[0, names.index(f"plant.{n}")] for n in pure.outputs_t0]
    assert first == list(fmu.outputs_t0.values())
    for name, want in pure.outputs_t0.items():
        assert abs(fmu.outputs_t0[name] - want) <= 1e-11 * abs(want), name
    assert summary["steps"] == 365
