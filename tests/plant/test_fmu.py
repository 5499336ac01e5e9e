"""The plant FMU alone, driven through fmpy, against the pure model."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy.fmi2 import fmi2LastSuccessfulTime
from fmpy.validation import validate_fmu

from cosim.engine.fmu_instance import FmuCallError, FmuInstance
from plant_fmu.fmu import ReservoirPlant
from plant_fmu.model import ReservoirModel
from tests.columns import assert_columns_close

DAY = 86400.0
OUTPUTS = [v.name for v in ReservoirPlant.TABLE.rows if v.causality == "output"]
N_WELLS = len(ReservoirPlant.TABLE.vrs("Q"))
Q_NAMES = [f"Q[{i + 1}]" for i in range(N_WELLS)]


def flux_series(n, seed=0):
    rng = np.random.default_rng(seed)
    steps = rng.choice([0.5, 1.0, 3.0, 10.0], size=n) * DAY
    return steps, rng.normal(-3.0, 4.0, size=(n, N_WELLS))


def started(path, name="plant", **params):
    fmu = FmuInstance(path, name)
    fmu.setup(0.0)
    if params:
        fmu.set(params)
    fmu.enter_initialization()
    fmu.exit_initialization()
    return fmu


def run(fmu, steps, fluxes, t0=0.0):
    q, y = fmu.group(Q_NAMES), fmu.group(OUTPUTS)
    t, out = t0, []
    for H, Q in zip(steps, fluxes):
        q.set(Q)
        fmu.step(t, H)
        t += H
        out.append(y.get().copy())
    return np.array(out)


def test_model_description_validates(plant_fmu_path):
    assert validate_fmu(str(plant_fmu_path)) == []


def test_every_variable_has_unit_and_description(plant_fmu_path):
    fmu = FmuInstance(plant_fmu_path, "md")
    try:
        for v in fmu.description.modelVariables:
            assert v.description
            assert v.type == "Integer" or v.unit
    finally:
        fmu.close()


def test_fmu_equals_pure_model(plant_fmu_path):
    steps, fluxes = flux_series(120)
    with started(plant_fmu_path) as fmu:
        got = run(fmu, steps, fluxes)
    model = ReservoirModel()
    want = []
    for H, Q in zip(steps, fluxes):
        model.step(Q, H)
        want.append(model.outputs())
    # the FMU steps with its C kernel: the same arithmetic, summed in another order
    assert_columns_close(OUTPUTS, got, np.array(want), 1e-11)


def test_fmu_reports_the_pressure_limits_as_the_pure_model(plant_fmu_path):
    """u_lower and u_upper set through the FMU, inside the field's range, so that
    area_below and area_above are both computed: equal to the pure model's."""
    from dataclasses import replace
    steps, fluxes = flux_series(60, seed=4)
    limits = {"u_lower": 34.9e6, "u_upper": 35.05e6}
    with started(plant_fmu_path, **limits) as fmu:
        got = run(fmu, steps, fluxes)
        assert fmu.get(["u_lower", "u_upper"]).tolist() == [34.9e6, 35.05e6]
    model = ReservoirModel(replace(ReservoirModel().params, **limits))
    want = []
    for H, Q in zip(steps, fluxes):
        model.step(Q, H)
        want.append(model.outputs())
        assert want[-1][OUTPUTS.index("u_min")] == model.state.u.min()
    assert_columns_close(OUTPUTS, got, np.array(want), 1e-11)
    below, above = got[:, OUTPUTS.index("area_below")], got[:, OUTPUTS.index("area_above")]
    assert below.max() > 0 and above.max() > 0
    assert np.all(below + above <= model.disc.area * (1 + 1e-12))


def test_initial_outputs_available_in_initialization_mode(plant_fmu_path):
    fmu = FmuInstance(plant_fmu_path, "init")
    try:
        fmu.setup(0.0)
        fmu.set({"initial_pressure": 30e6})
        fmu.enter_initialization()
        y = dict(zip(OUTPUTS, fmu.get(OUTPUTS)))
        assert y["y_u[1]"] == pytest.approx(30e6, rel=1e-14)
        assert y["events"] == 0.0
    finally:
        fmu.close()


def test_state_round_trips_reproduce_an_uninterrupted_run_bitwise(plant_fmu_path):
    steps, fluxes = flux_series(60, seed=3)
    with started(plant_fmu_path, "a") as a:
        reference = run(a, steps, fluxes)
    with started(plant_fmu_path, "b") as b, started(plant_fmu_path, "c") as c:
        run(b, steps[:30], fluxes[:30])
        blob = b.get_state_bytes()
        t_mid = float(np.sum(steps[:30]))
        # continue in the same instance after a detour, and in another instance
        run(b, steps[30:40], fluxes[30:40] * 2, t0=t_mid)
        b.set_state_bytes(blob)
        again = run(b, steps[30:], fluxes[30:], t0=t_mid)
        c.set_state_bytes(blob)
        other = run(c, steps[30:], fluxes[30:], t0=t_mid)
    assert np.array_equal(again, reference[30:])
    assert np.array_equal(other, reference[30:])


def test_reset_then_rerun_reproduces_first_run(plant_fmu_path):
    steps, fluxes = flux_series(40, seed=5)
    with started(plant_fmu_path, "r") as fmu:
        first = run(fmu, steps, fluxes)
        fmu.reset()
        fmu.setup(0.0)
        fmu.enter_initialization()
        fmu.exit_initialization()
        second = run(fmu, steps, fluxes)
    assert np.array_equal(first, second)


def test_two_instances_are_independent(plant_fmu_path):
    steps, fluxes = flux_series(30, seed=7)
    with started(plant_fmu_path, "alone") as fmu:
        alone_a = run(fmu, steps, fluxes)
    with started(plant_fmu_path, "x") as x, started(plant_fmu_path, "y", refinement=1) as y:
        got_a, t = [], 0.0
        for H, Q in zip(steps, fluxes):  # interleaved, with different inputs and meshes
            got_a.append(run(x, [H], [Q], t0=t)[0])
            run(y, [H], [-Q], t0=t)
            t += H
    assert np.array_equal(np.array(got_a), alone_a)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_discarded_and_state_kept(plant_fmu_path, bad):
    steps, fluxes = flux_series(10, seed=9)
    with started(plant_fmu_path, "ref") as ref:
        want = run(ref, steps, fluxes)
    with started(plant_fmu_path, "bad") as fmu:
        run(fmu, steps[:5], fluxes[:5])
        t = float(np.sum(steps[:5]))
        poisoned = fluxes[5].copy()
        poisoned[12] = bad
        with pytest.raises(FmuCallError) as err:
            run(fmu, [steps[5]], [poisoned], t0=t)
        assert err.value.status == "Discard"
        assert "Q[13]" in str(err.value)
        rest = run(fmu, steps[5:], fluxes[5:], t0=t)
    assert np.array_equal(rest, want[5:])


@pytest.mark.parametrize("step", [0.0, -DAY, np.nan, np.inf])
def test_bad_step_size_is_refused(plant_fmu_path, step):
    """Not a step at all, so not one to retry shorter: fmi2Error, and the call changes
    nothing (the next correct step goes on from t = 0)."""
    with started(plant_fmu_path, "step") as fmu:
        with pytest.raises(FmuCallError, match="step size") as err:
            fmu.step(0.0, step)
        assert err.value.status == "Error"
        fmu.step(0.0, DAY)  # still usable


def test_step_from_wrong_time_is_discarded(plant_fmu_path):
    with started(plant_fmu_path, "time") as fmu:
        with pytest.raises(FmuCallError, match="FMU is at t = 0"):
            fmu.step(5 * DAY, DAY)


@pytest.mark.parametrize("point", [np.nan, np.inf, -np.inf])
def test_non_finite_communication_point_is_an_error_and_changes_nothing(plant_fmu_path,
                                                                        point):
    """A NaN point was once taken: the FMU's time became NaN, and with it the check that
    a step starts at the FMU's time."""
    with started(plant_fmu_path, "point") as fmu:
        run(fmu, [DAY], [np.full(N_WELLS, -1.0)])
        before = fmu.group(OUTPUTS).get().copy()
        with pytest.raises(FmuCallError, match="is not finite") as err:
            fmu.step(point, DAY)
        assert err.value.status == "Error"
        assert fmu.fmu.getRealStatus(fmi2LastSuccessfulTime) == DAY
        assert np.array_equal(fmu.group(OUTPUTS).get(), before)
        with pytest.raises(FmuCallError, match="FMU is at t = 86400"):
            fmu.step(5 * DAY, DAY)
        run(fmu, [DAY], [np.full(N_WELLS, -1.0)], t0=DAY)


def test_non_finite_result_from_finite_inputs_is_an_error(plant_fmu_path):
    """Q = 1e308 m3/s is finite, the pressures it gives are not, and no retry or shorter
    step changes that: fmi2Error (fmpy and fmusim retry a discarded step forever), with
    the state kept."""
    steps, fluxes = flux_series(4, seed=3)
    with started(plant_fmu_path, "ref") as ref:
        want = run(ref, steps, fluxes)
    with started(plant_fmu_path, "huge") as fmu:
        huge = fluxes[0].copy()
        huge[3] = 1e308
        for _ in range(2):
            with pytest.raises(FmuCallError, match="non-finite pressures") as err:
                run(fmu, [steps[0]], [huge])
            assert err.value.status == "Error"
        assert np.array_equal(run(fmu, steps, fluxes), want)


@pytest.mark.parametrize("name,value", [("compressibility", -1.0), ("diffusivity", 0.0),
                                        ("max_step", np.nan), ("refinement", 9)])
def test_invalid_parameter_fails_initialisation_naming_it(plant_fmu_path, name, value):
    fmu = FmuInstance(plant_fmu_path, "param")
    try:
        fmu.setup(0.0)
        fmu.set({name: value})
        fmu.enter_initialization()
        with pytest.raises(FmuCallError, match=name) as err:
            fmu.exit_initialization()
        assert err.value.status == "Error"
        with pytest.raises(FmuCallError, match=f"error state: invalid parameters: {name}"):
            fmu.step(0.0, DAY)
    finally:
        fmu.close()


def test_corrupted_state_blob_is_refused(plant_fmu_path):
    with started(plant_fmu_path, "blob") as fmu:
        blob = bytearray(fmu.get_state_bytes())
        blob[len(blob) // 2] ^= 0xFF
        with pytest.raises(FmuCallError, match="corrupted"):
            fmu.set_state_bytes(bytes(blob))
    with started(plant_fmu_path, "pickle") as fmu:
        import pickle
        with pytest.raises(FmuCallError, match="bad magic"):
            fmu.set_state_bytes(pickle.dumps({"u": 1}))


def test_parameter_cannot_change_while_stepping(plant_fmu_path):
    with started(plant_fmu_path, "late") as fmu:
        with pytest.raises(FmuCallError, match="cannot be set in the step state"):
            fmu.set({"diffusivity": 1.0})


SELF_CONTAINED = """
import json, sys
import fmpy
from fmpy.fmi2 import FMU2Slave
path, n = sys.argv[1], int(sys.argv[2])
md = fmpy.read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
unzip = fmpy.extract(path)
f = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="ReservoirPlant",
              instanceName="alone")
f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
f.exitInitializationMode()
for k in range(n):
    f.setReal([vr[f"Q[{i}]"] for i in range(1, 30)], [-2.0] * 29)
    f.doStep(currentCommunicationPoint=k * 86400.0, communicationStepSize=86400.0)
y = f.getReal([v.valueReference for v in md.modelVariables if v.causality == "output"])
f.terminate(); f.freeInstance()
# the FMU's code, under its private package name (fmi_facade.private_names)
mine = [m for m in sys.modules.values() if m.__name__.endswith(".plant_fmu.fmu")]
print(json.dumps({"y": y, "from_fmu": len(mine) == 1 and mine[0].__file__.startswith(str(unzip))}))
"""


def test_fmu_runs_from_its_own_resources(plant_fmu_path, tmp_path):
    """A fresh interpreter that never imported our packages: the FMU's own copy of the
    code and of the geometry file runs, and gives the pure model's outputs."""
    import json
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run([sys.executable, "-c", SELF_CONTAINED, str(plant_fmu_path), "20"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["from_fmu"]
    model = ReservoirModel()
    for _ in range(20):
        model.step(np.full(29, -2.0), DAY)
    np.testing.assert_allclose(result["y"], model.outputs(), rtol=1e-12, atol=0)
