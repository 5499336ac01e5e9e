"""The controller FMU alone, through fmpy's low-level FMI 2.0 API: the model description
validates, a run equals the pure law, state round trips are exact, bad inputs and bad
parameters are refused as documented."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from controller_fmu.build import build_controller_fmu
from controller_fmu.gains import PaperGains
from controller_fmu.law import SampledSuperTwisting, SuperTwistingLaw, tracking_errors
from controller_fmu.nominal import nominal_B0
from controller_fmu.table import default_weights
from controller_fmu.weights import optimise_weights, scenario_pattern
from fmi_facade.variables import SECONDS_PER_DAY as DAY
from fmi_facade.variables import SECONDS_PER_YEAR as YR
from reservoir.parameters import PlantParameters
from reservoir.regions import output_regions

REGIONS = output_regions()
PLANT = PlantParameters()
SI = PaperGains().si()
H = DAY
DISCARD, ERROR, FATAL = 2, 3, 4


@pytest.fixture(scope="module")
def fmu(fmu_dir):
    path = build_controller_fmu(fmu_dir)
    md = fmpy.read_model_description(str(path))
    return path, md, fmpy.extract(str(path)), {v.name: v.valueReference for v in md.modelVariables}


class Instance:
    """One FMU instance with the start-up order of FMI 2.0."""

    def __init__(self, fmu, name="ctrl", reals=None, integers=None, logging=False):
        path, self.md, unzipped, self.vr = fmu
        self.f = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped,
                           modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName=name)
        self.f.instantiate(loggingOn=logging)
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        for k, v in (reals or {}).items():
            self.f.setReal([self.vr[k]], [v])
        for k, v in (integers or {}).items():
            self.f.setInteger([self.vr[k]], [v])

    def vrs(self, prefix, n):
        return [self.vr[f"{prefix}[{i + 1}]"] for i in range(n)]

    def set_inputs(self, y_u, y_R, r_u, r_R, D):
        names = self.vrs("y_u", 5) + [self.vr["y_R[1]"]] + self.vrs("r_u", 5) \
            + [self.vr["r_R[1]"]] + self.vrs("D", 2)
        self.f.setReal(names, list(np.concatenate([y_u, [y_R], r_u, [r_R], D])))

    def outputs(self):
        out = {k: np.array(self.f.getReal(self.vrs(k, n))) for k, n in
               (("Q", 29), ("sigma", 6), ("nu", 6), ("demand_residual", 2))}
        out["limit_active"] = self.f.getInteger([self.vr["limit_active"]])[0]
        return out

    def close(self):
        # fmi2FreeInstance is allowed in every state; fmi2Terminate only after
        # initialization, which not every test reaches
        self.f.freeInstance()


def inputs(k):
    """Input time series at t_k: drifting pressures, sigmoid references, seasonal demand."""
    t = k * H
    y_u = 35e6 - 0.5e6 * t / YR + 2e4 * np.sin(np.arange(1, 6) + t / (30 * DAY))
    r_u = 35e6 - 3e6 / (1 + np.exp(-(t / YR - 0.2) * 20)) + np.arange(5) * 1e4
    y_R = PLANT.background_rate * (1.5 + 0.5 * np.sin(t / (50 * DAY)))
    D = np.array([-1.5 * (1 + 0.3 * np.sin(2 * np.pi * t / YR)), 2.0 * (1 + 0.1 * np.cos(t / YR))])
    return y_u, y_R, r_u, PLANT.background_rate, D


def pure_run(steps, W, Q_max=None):
    B0 = nominal_B0(REGIONS, SI["beta0"], PLANT.thickness)
    ctrl = SampledSuperTwisting(SuperTwistingLaw(B0, SI["K1"], SI["K2"], SI["l"], W, Q_max))
    out = []
    for k in range(steps + 1):
        y_u, y_R, r_u, r_R, D = inputs(k)
        sigma = tracking_errors(y_u, [y_R], r_u, [r_R], SI["gamma10"], SI["R0star"])
        D = D[: len(W)]
        res = ctrl.start(sigma, D) if k == 0 else ctrl.step(H, sigma, D)
        residual = np.zeros(2)
        residual[: len(W)] = W @ res.Q - D
        out.append({"Q": res.Q, "sigma": sigma, "nu": ctrl.nu.copy(),
                    "demand_residual": residual})
    return out


def fmu_run(inst, steps, start=0, stop_early=None):
    out = []
    for k in range(start, steps + 1):
        inst.set_inputs(*inputs(k))
        if k == 0:
            inst.f.exitInitializationMode()
        else:
            inst.f.doStep(currentCommunicationPoint=(k - 1) * H, communicationStepSize=H)
        out.append(inst.outputs())
    return out


def assert_same_runs(a, b):
    """Two runs of :func:`fmu_run`, output by output, bit for bit."""
    for x, y in zip(a, b):
        for key in x:
            assert np.array_equal(x[key], y[key])


W2 = optimise_weights(nominal_B0(REGIONS, SI["beta0"], PLANT.thickness),
                      scenario_pattern(2, 29), starts=4).W


def scenario2_parameters():
    reals = {f"W[{r + 1},{j + 1}]": float(W2[r, j]) for r in range(2) for j in range(29)}
    reals["Q_max"] = 0.08  # tight enough that the limits act on this run
    return reals, {"n_demand": 2, "rate_limit": 1}


def feedforward(k):
    """A schedule Q_ff at t_k that does not meet the demand: only its part with W x = 0
    may pass."""
    return 0.2 * np.sin(np.arange(1, 30) * (1 + 0.01 * k))


def test_fmu_with_feedforward_equals_pure_law(fmu):
    steps, W, Q_max = 90, W2, 0.08
    reals, integers = scenario2_parameters()
    inst = Instance(fmu, reals=reals, integers=integers)
    ctrl = SampledSuperTwisting(SuperTwistingLaw(
        nominal_B0(REGIONS, SI["beta0"], PLANT.thickness), SI["K1"], SI["K2"], SI["l"], W,
        Q_max))
    for k in range(steps + 1):
        y_u, y_R, r_u, r_R, D = inputs(k)
        inst.set_inputs(y_u, y_R, r_u, r_R, D)
        inst.f.setReal(inst.vrs("Q_ff", 29), list(feedforward(k)))
        sigma = tracking_errors(y_u, [y_R], r_u, [r_R], SI["gamma10"], SI["R0star"])
        if k == 0:
            inst.f.exitInitializationMode()
            ref = ctrl.start(sigma, D, feedforward(k))
        else:
            inst.f.doStep(currentCommunicationPoint=(k - 1) * H, communicationStepSize=H)
            ref = ctrl.step(H, sigma, D, feedforward(k))
        got = inst.outputs()
        # the FMU steps with its C kernel: the same arithmetic in another order
        assert np.abs(got["Q"] - ref.Q).max() <= 1e-12 * np.abs(ref.Q).max()
        # 0.08 m^3/s cannot deliver this demand: the residual is reported, not hidden
        residual = W @ ref.Q - D
        assert np.abs(got["demand_residual"] - residual).max() <= 1e-12 * np.abs(D).max()
        assert np.abs(residual).max() > 1e-3 * np.abs(D).max()
    inst.close()


# ----- description ----------------------------------------------------------------------
def test_model_description_validates(fmu):
    path, md, _, vr = fmu
    assert validate_fmu(str(path)) == []
    assert md.coSimulation.modelIdentifier == "SuperTwistingController"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    real = [v for v in md.modelVariables if v.type == "Real"]
    assert all(v.unit for v in real) and all(v.description for v in md.modelVariables)


def test_output_dependencies_are_declared_honestly(fmu):
    _, md, _, _ = fmu
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    inputs_ = {v.name for v in md.modelVariables if v.causality == "input"}
    assert len(inputs_) == 14 + 29  # y, r, D and the feedforward Q_ff[1..29]
    assert deps["Q[17]"] == inputs_ and deps["demand_residual[1]"] == inputs_
    assert deps["sigma[2]"] == {"y_u[2]", "r_u[2]"} and deps["sigma[6]"] == {"y_R[1]", "r_R[1]"}
    assert deps["nu[3]"] == set()  # nu(t+H) uses only samples held from earlier calls
    initial = {u.variable.name for u in md.initialUnknowns}
    assert {"Q[1]", "sigma[6]", "nu[1]"} <= initial


# ----- a run equals the pure law --------------------------------------------------------
@pytest.mark.parametrize("case", ["scenario1", "scenario2_with_limits"])
def test_fmu_run_equals_pure_law(fmu, case):
    steps = 120
    if case == "scenario1":
        inst, ref = Instance(fmu), pure_run(steps, default_weights()[:1])
    else:
        reals, integers = scenario2_parameters()
        inst, ref = Instance(fmu, reals=reals, integers=integers), pure_run(steps, W2, 0.08)
    got = fmu_run(inst, steps)
    inst.close()
    for a, b in zip(got, ref):
        for key in b:
            scale = max(np.abs(b[key]).max(), 1e-300)
            if key == "demand_residual":  # W Q - D: round-off of terms of size W Q
                scale = max(scale, 29 * np.abs(b["Q"]).max())
            assert np.abs(a[key] - b[key]).max() <= 1e-12 * scale, key
    if case != "scenario1":
        assert np.abs(np.concatenate([g["Q"] for g in got])).max() <= 0.08 * (1 + 1e-14)
        assert sum(g["limit_active"] for g in got) > 10  # the limits did act


def test_initial_command_comes_from_initial_inputs(fmu):
    inst = Instance(fmu)
    ref = pure_run(0, default_weights()[:1])[0]
    inst.set_inputs(*inputs(0))
    assert np.allclose(inst.outputs()["Q"], ref["Q"], rtol=1e-12, atol=0)
    y_u, y_R, r_u, r_R, D = inputs(0)
    inst.set_inputs(y_u + 1e5, y_R, r_u, r_R, D)  # still initialization mode: Q follows
    assert not np.allclose(inst.outputs()["Q"], ref["Q"])
    inst.close()


SELF_CONTAINED = """
import json, sys
import numpy as np, fmpy
from fmpy.fmi2 import FMU2Slave
path, inputs = sys.argv[1], json.loads(sys.argv[2])
md = fmpy.read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
f = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path),
              modelIdentifier="SuperTwistingController", instanceName="alone")
f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
names = [f"y_u[{i}]" for i in range(1, 6)] + ["y_R[1]"] + [f"r_u[{i}]" for i in range(1, 6)] \\
    + ["r_R[1]", "D[1]", "D[2]"]
out = []
for k, values in enumerate(inputs):
    f.setReal([vr[n] for n in names], values)
    if k == 0:
        f.exitInitializationMode()
    else:
        f.doStep(currentCommunicationPoint=(k - 1) * 86400.0, communicationStepSize=86400.0)
    out.append(f.getReal([vr[f"Q[{j}]"] for j in range(1, 30)]))
f.terminate(); f.freeInstance()
print(json.dumps(out))
"""


def test_fmu_runs_from_its_own_resources(fmu, tmp_path):
    """A fresh interpreter without the repository on sys.path: the FMU carries its code
    and the geometry file."""
    path = fmu[0]
    series = [np.concatenate([y_u, [y_R], r_u, [r_R], D]).tolist()
              for y_u, y_R, r_u, r_R, D in (inputs(k) for k in range(4))]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run([sys.executable, "-c", SELF_CONTAINED, str(path), json.dumps(series)],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    got = np.array(json.loads(run.stdout.strip().splitlines()[-1]))
    ref = np.array([r["Q"] for r in pure_run(3, default_weights()[:1])])
    assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()


def test_build_is_reused_when_up_to_date(fmu):
    path = fmu[0]
    before = path.stat().st_mtime_ns
    assert build_controller_fmu(path.parent) == path
    assert path.stat().st_mtime_ns == before


# ----- state --------------------------------------------------------------------------------
def test_get_set_state_reproduces_a_run_bitwise(fmu):
    inst = Instance(fmu)
    fmu_run(inst, 10)
    state = inst.f.getFMUstate()
    first = fmu_run(inst, 20, start=11)
    inst.f.setFMUstate(state)
    again = fmu_run(inst, 20, start=11)
    inst.f.freeFMUstate(state)
    inst.close()
    assert_same_runs(first, again)


def test_serialized_state_restores_in_a_new_instance_bitwise(fmu):
    reals, integers = scenario2_parameters()
    inst = Instance(fmu, reals=reals, integers=integers)
    fmu_run(inst, 10)
    state = inst.f.getFMUstate()
    blob = inst.f.serializeFMUstate(state)
    inst.f.freeFMUstate(state)
    first = fmu_run(inst, 20, start=11)
    inst.close()

    other = Instance(fmu, name="restored")  # default parameters: the state carries them
    restored = other.f.deSerializeFMUstate(blob)
    other.f.setFMUstate(restored)
    other.f.freeFMUstate(restored)
    again = fmu_run(other, 20, start=11)
    other.close()
    assert bytes(blob[:8]) == b"ISCSTATE"  # the shared pickle-free format
    assert_same_runs(first, again)


# ----- refusals -----------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_is_discarded_with_state_untouched(fmu, bad, capfd):
    inst = Instance(fmu, logging=True)
    reference = Instance(fmu, name="reference")
    fmu_run(inst, 5)
    fmu_run(reference, 5)
    y_u, y_R, r_u, r_R, D = inputs(6)
    y_u[1] = bad
    inst.set_inputs(y_u, y_R, r_u, r_R, D)
    with pytest.raises(FMICallException) as err:
        inst.f.doStep(currentCommunicationPoint=5 * H, communicationStepSize=H)
    assert err.value.status == DISCARD
    assert "y_u[2]" in capfd.readouterr().out
    assert_same_runs(fmu_run(inst, 8, start=6), fmu_run(reference, 8, start=6))
    inst.close()
    reference.close()


def test_non_finite_command_from_finite_inputs_is_an_error(fmu, capfd):
    """y_R = 1e308 is finite, sigma_R = (y_R - r_R) / (gamma10 R*0) is not, and no retry
    changes that: fmi2Error, where fmpy and fmusim retry a discarded step forever."""
    inst = Instance(fmu, logging=True)
    reference = Instance(fmu, name="reference")
    fmu_run(inst, 3)
    fmu_run(reference, 3)
    y_u, y_R, r_u, r_R, D = inputs(4)
    inst.set_inputs(y_u, 1e308, r_u, r_R, D)
    with pytest.raises(FMICallException) as err:
        inst.f.doStep(currentCommunicationPoint=3 * H, communicationStepSize=H)
    assert err.value.status == ERROR
    assert "would not be finite" in capfd.readouterr().out
    assert_same_runs(fmu_run(inst, 6, start=4), fmu_run(reference, 6, start=4))
    inst.close()
    reference.close()


@pytest.mark.parametrize("point", [np.nan, np.inf])
def test_non_finite_communication_point_is_an_error(fmu, point, capfd):
    inst = Instance(fmu, logging=True)
    fmu_run(inst, 2)
    with pytest.raises(FMICallException) as err:
        inst.f.doStep(currentCommunicationPoint=point, communicationStepSize=H)
    assert err.value.status == ERROR
    assert "is not finite" in capfd.readouterr().out
    with pytest.raises(FMICallException):  # the FMU's time is still 2 H, not NaN
        inst.f.doStep(currentCommunicationPoint=7 * H, communicationStepSize=H)
    fmu_run(inst, 4, start=3)
    inst.close()


def test_a_step_that_would_end_at_an_infinite_time_is_an_error(fmu, capfd):
    """The controller takes any positive finite step; from t = 1e308 s a step of 1e308 s
    would end at inf, which fmi2LastSuccessfulTime would then report."""
    from fmpy.fmi2 import fmi2LastSuccessfulTime
    path, md, unzipped, vr = fmu
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="late")
    f.instantiate(loggingOn=True)
    f.setupExperiment(startTime=1e308)
    f.enterInitializationMode()
    f.exitInitializationMode()
    with pytest.raises(FMICallException) as err:
        f.doStep(currentCommunicationPoint=1e308, communicationStepSize=1e308)
    assert err.value.status == ERROR
    assert "not finite" in capfd.readouterr().out
    assert f.getRealStatus(fmi2LastSuccessfulTime) == 1e308
    f.doStep(currentCommunicationPoint=1e308, communicationStepSize=1e292)
    f.freeInstance()


@pytest.mark.parametrize("reals, message", [
    ({"beta0": 2.5 * 5.7e-10}, "beta0 < 2 beta"),
    ({"l": 0.5}, "l = 0.5 is outside its range [-1.0, 0.0]"),  # declared min and max
    ({"K2[3]": -1.0}, "K2[3] = -1.0 is outside its range [1e-12, 1000000.0]"),
    ({f"W[1,{j + 1}]": 1.0 for j in range(29)}, "B0 W̄ must have full row rank"),
    ({"gamma10": 1e-6}, "|Delta B_R| < 1"),
    ({"gain_time_unit": 0.0}, "gain_time_unit = 0.0 s is outside its range [1.0, "),
    ({"Q_max": 1e308}, "Q_max = 1e+308 m3/s is outside its range [1e-06, 1000000.0] m3/s"),
])
def test_bad_parameter_is_refused_at_exit_initialization(fmu, reals, message, capfd):
    """fmi_facade contract: the refusal is fmi2Error with a log line naming the condition,
    the instance enters the error state, and every doStep is then refused with the
    reason."""
    inst = Instance(fmu, reals=reals, logging=True)
    inst.set_inputs(*inputs(0))
    with pytest.raises(FMICallException) as err:
        inst.f.exitInitializationMode()
    assert err.value.status == ERROR
    log = capfd.readouterr().out
    assert "[ERROR] invalid parameters" in log and message in log
    with pytest.raises(FMICallException) as err:
        inst.f.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert err.value.status == ERROR
    assert message in capfd.readouterr().out
    inst.close()


def test_second_demand_row_needs_its_weights(fmu, capfd):
    inst = Instance(fmu, integers={"n_demand": 2}, logging=True)  # row 2 left at zero
    with pytest.raises(FMICallException):
        inst.f.exitInitializationMode()
    assert "W must have full row rank" in capfd.readouterr().out
    with pytest.raises(FMICallException):
        inst.f.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    inst.close()


def test_non_finite_initial_input_is_refused(fmu, capfd):
    inst = Instance(fmu, logging=True)
    y_u, y_R, r_u, r_R, D = inputs(0)
    inst.set_inputs(y_u, np.nan, r_u, r_R, D)
    with pytest.raises(FMICallException) as err:
        inst.f.exitInitializationMode()
    assert err.value.status == ERROR
    assert "y_R[1] = nan is not finite" in capfd.readouterr().out
    inst.set_inputs(*inputs(0))  # still in initialization mode: the master may fix it
    inst.f.exitInitializationMode()
    ref = pure_run(1, default_weights()[:1])
    inst.set_inputs(*inputs(1))
    inst.f.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert np.allclose(inst.outputs()["Q"], ref[1]["Q"], rtol=1e-12, atol=0)
    inst.close()
