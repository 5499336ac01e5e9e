"""Bad values into both FMUs through fmpy, found by hypothesis: NaN, +-Inf, denormals and
huge numbers into every input and every parameter, and step sizes that are negative,
zero, not finite or enormous. Each call either succeeds with finite outputs or is
refused with a message; a refused step leaves the state as it was; nothing crashes.

Refusing everything would pass those checks, so the same file also requires the other
half of the contract:

* modest, physically sensible values ARE accepted, and the result obeys the physics
  checked independently of the FMU's code: well rates |Q_j| <= 10 m3/s over steps of
  1 h to 30 d move the plant's mean pressure by exactly H sum(Q) / (beta h A) (backward
  Euler conserves mass to round-off; A from the outline in the geometry file by the
  shoelace formula), and the controller's outputs satisfy sigma = [y_u - r_u,
  (y_R - r_R)/(gamma10 R*0)] (eq:error) and W Q = D (eq:restriction); every parameter
  within +-50 % of its default (inside its declared min/max) is accepted and the FMU
  steps with finite outputs;
* values the FMUs' own declarations forbid are refused with a reason naming the
  variable: a non-finite input (fmi2Discard naming the first non-finite input), a
  non-finite parameter or one below the declared min or above the declared max of the
  modelDescription (logged "invalid parameters: <name> ..." at
  fmi2ExitInitializationMode, which FmuInstance turns into FmuCallError), a step size
  that is not positive and finite, a communication point that is not finite or not the
  FMU's time (fmi2Error), and a plant step that needs more than MAX_SUBSTEPS sub-steps
  (fmi2Discard: a shorter step is taken).

Every parameter has a declared range (tests/robustness/test_parameter_ranges.py), so a
parameter the FMU accepts steps a day of the default inputs with finite outputs. Finite
but absurd inputs (y_u = 1e30, Q = 1e308) must step with finite outputs, or be refused
with fmi2Error because the result would not be finite (no retry can cure that: fmpy and
fmusim retry a Discard forever), with the state kept.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi2 import fmi2LastSuccessfulTime
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.engine.fmu_instance import FmuCallError, FmuInstance
from plant_fmu.fmu import MAX_SUBSTEPS
from reservoir.geometry import load_geometry
from reservoir.units import SECONDS_PER_YEAR

SPECIAL = [math.nan, math.inf, -math.inf, 5e-324, -5e-324, 2.2e-308, 1e308, -1e308, 0.0,
           -0.0, 1e30, -1e30]
values = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True))
NON_FINITE = [math.nan, math.inf, -math.inf]
EXAMPLES = 100  # the "anything goes" fuzzing
SENSIBLE_EXAMPLES = 40  # each of the acceptance and refusal contracts
_quiet = {"deadline": None, "derandomize": True,
          "suppress_health_check": [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]}
fuzz = settings(max_examples=EXAMPLES, **_quiet)
sensible = settings(max_examples=SENSIBLE_EXAMPLES, **_quiet)

HOUR, DAY, MPA = 3600.0, 86400.0, 1e6
EVENTS_PER_YEAR = 1.0 / SECONDS_PER_YEAR
WELL_RATE = 10.0  # m3/s, far beyond a Groningen cluster (~1.5 m3/s for the whole field)
#: integer parameters: the values that make sense with the other defaults. refinement is
#: kept to 0..1 (level 2 would cost a 7120-triangle factorisation per example); n_demand
#: = 2 needs a second W row, which is zero by default (refused: W not of full row rank).
SENSIBLE_INTEGERS = {"refinement": [0, 1], "n_demand": [0, 1], "rate_limit": [0, 1]}


def _names(inst, causality, type_="Real"):
    return [v.name for v in inst.description.modelVariables
            if v.causality == causality and v.type == type_]


def _names_the_variable(message: str, name: str) -> bool:
    """The reason names the variable, or its vector (``K1`` for ``K1[3]``), with
    underscores or spaces (``B0 incidence`` for ``B0_incidence[1,2]``)."""
    base = name.split("[")[0]
    return any(s in message for s in (name, base, base.replace("_", " ")))


def _outline_area_m2() -> float:
    x, y = np.asarray(load_geometry().outline_km, float).T * 1e3
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@pytest.fixture(scope="module", params=["plant", "controller"])
def running(request, plant_fmu_path, controller_fmu_path):
    path = plant_fmu_path if request.param == "plant" else controller_fmu_path
    with FmuInstance(path, request.param) as inst:
        inst.setup(0.0)
        inst.enter_initialization()
        inst.exit_initialization()
        inst.clock = [0.0]
        inst.clean = inst.get_state_bytes()
        yield inst


# ----- inputs ------------------------------------------------------------------------------
@fuzz
@given(data=st.data())
def test_any_inputs_are_stepped_or_refused_with_the_state_kept(running, data):
    inst = running
    names = _names(inst, "input")
    inputs = inst.group(names)
    outputs = inst.group(_names(inst, "output"))
    chosen = data.draw(st.lists(values, min_size=inputs.n, max_size=inputs.n))
    before = outputs.get().copy()
    inputs.set(chosen)
    state = inst.get_state_bytes()  # the whole state, inputs included
    t = inst.clock[0]
    bad = [n for n, v in zip(names, chosen) if not math.isfinite(v)]
    try:
        inst.step(t, 86400.0)
    except FmuCallError as exc:
        assert "the state is unchanged" in str(exc)
        if bad:  # the first non-finite input, by name and value: another input cures it
            assert exc.status == "Discard" and f"input {bad[0]} = " in str(exc), exc
        else:  # finite inputs, valid parameters: no retry cures it
            assert exc.status == "Error", exc
            assert "would not be finite" in str(exc) or "non-finite" in str(exc), exc
        assert np.array_equal(outputs.get(), before, equal_nan=True)
        assert inst.get_state_bytes() == state
    else:
        assert not bad, f"non-finite inputs {bad} were accepted"
        assert np.all(np.isfinite(outputs.get()))
        inst.clock[0] = t + 86400.0


def _sensible_input(name: str):
    """Well rates, feedforward rates and demands |.| <= 10 m3/s, pressures 1..50 MPa, seismicity rates
    0.01..100 events/yr."""
    kind = name.split("[")[0]
    if kind in ("Q", "D", "Q_ff"):
        return st.floats(-WELL_RATE, WELL_RATE)
    if kind in ("y_u", "r_u"):
        return st.floats(1 * MPA, 50 * MPA)
    assert kind in ("y_R", "r_R"), name
    return st.floats(0.01 * EVENTS_PER_YEAR, 100 * EVENTS_PER_YEAR)


@sensible
@given(data=st.data(), step=st.floats(HOUR, 30 * DAY))
def test_sensible_inputs_and_steps_are_accepted_and_obey_the_physics(running, data, step):
    """From the clean initial state (the fuzzing above leaves extreme ones behind)."""
    inst = running
    inst.set_state_bytes(inst.clean)
    inst.clock[0] = 0.0
    names = _names(inst, "input")
    values = {n: data.draw(_sensible_input(n), label=n) for n in names}
    inst.group(names).set([values[n] for n in names])
    output_names = _names(inst, "output")
    before = dict(zip(output_names, inst.group(output_names).get().copy()))
    inst.step(0.0, step)  # must not raise
    out = dict(zip(output_names, inst.group(output_names).get().copy()))
    assert all(math.isfinite(v) for v in out.values()), out
    if inst.name == "plant":
        beta, h = inst.get(["compressibility", "thickness"])
        Q = sum(v for n, v in values.items() if n.startswith("Q["))
        expected = step * Q / (beta * h * _outline_area_m2())
        assert out["u_mean"] - before["u_mean"] == pytest.approx(expected, rel=1e-9, abs=1e-4)
        assert out["events"] >= before["events"]  # R > 0: the count never falls
        assert out["y_R[1]"] > 0 and out["R_mean"] > 0  # the exact logistic keeps R > 0
    else:
        gamma10, R0star = inst.get(["gamma10", "R0star"])
        m_u = sum(n.startswith("y_u[") for n in names)
        sigma = [values[f"y_u[{i}]"] - values[f"r_u[{i}]"] for i in range(1, m_u + 1)] \
            + [(values["y_R[1]"] - values["r_R[1]"]) / (gamma10 * R0star)]
        assert [out[f"sigma[{i}]"] for i in range(1, m_u + 2)] == pytest.approx(sigma,
                                                                                 rel=1e-12)
        Q = np.array([out[n] for n in output_names if n.startswith("Q[")])
        W = inst.get([f"W[1,{j}]" for j in range(1, len(Q) + 1)])
        scale = np.abs(W) @ np.abs(Q) + abs(values["D[1]"])
        assert W @ Q == pytest.approx(values["D[1]"], abs=1e-9 * scale)
        assert out["demand_residual[1]"] == pytest.approx(0.0, abs=1e-9 * scale)
        assert out["demand_residual[2]"] == 0.0  # n_demand = 1: the second row is unused
    inst.step(step, HOUR)  # the FMU is at t = step now


# ----- step sizes --------------------------------------------------------------------------
@fuzz
@given(step=st.one_of(st.sampled_from([0.0, -0.0, -1.0, -1e308, math.nan, math.inf,
                                       -math.inf, 1e300, 1e200, 5e-324]),
                      st.floats(allow_nan=True, allow_infinity=True)))
def test_any_step_size_is_taken_or_refused(running, step):
    """Not positive and finite: refused, saying so. The plant cuts H into sub-steps of at
    most max_step and refuses a step that needs more than MAX_SUBSTEPS of them (it could
    hang the host); every shorter positive step is taken. The controller takes every
    positive finite step unless its result would not be finite (fmi2Error)."""
    inst = running
    inst.set_state_bytes(inst.clean)  # the input fuzzing may have left extreme states
    inst.clock[0] = t = 0.0
    inputs = inst.group(_names(inst, "input"))
    inputs.set(np.ones(inputs.n) * (0.0 if inst.name == "plant" else 1e7))
    cap = MAX_SUBSTEPS * inst.get(["max_step"])[0] if inst.name == "plant" else math.inf
    try:
        inst.step(t, step)
    except FmuCallError as exc:
        # an invalid argument is fmi2Error; a step that may be retried shorter is Discard
        assert "the state is unchanged" in str(exc) and not exc.from_log, exc
        if not (math.isfinite(step) and step > 0):
            assert exc.status == "Error" and "communication step size" in str(exc), exc
        elif inst.name == "plant":
            assert exc.status == "Discard", exc
            assert step > cap * (1 - 1e-9) and "max_step" in str(exc), exc
        else:
            assert exc.status == "Error" and "would not be finite" in str(exc), exc
    else:
        assert math.isfinite(step) and step > 0 and step <= cap * (1 + 1e-9)
        assert np.all(np.isfinite(inst.group(_names(inst, "output")).get()))
        inst.clock[0] = t + step
    # the instance still works
    inst.step(inst.clock[0], 3600.0)
    inst.clock[0] += 3600.0


# ----- communication points ----------------------------------------------------------------
@fuzz
@given(point=st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308,
                                        -1e308, 86400.0]), values))
def test_any_communication_point_is_taken_only_at_the_fmus_time(running, point):
    """Refused with fmi2Error unless it is the FMU's time: a NaN point was once taken,
    and the FMU's time and fmi2LastSuccessfulTime became NaN."""
    inst = running
    inst.set_state_bytes(inst.clean)
    inst.clock[0] = 0.0
    inputs = inst.group(_names(inst, "input"))
    inputs.set(np.ones(inputs.n) * (0.0 if inst.name == "plant" else 1e7))
    inst.step(0.0, 3600.0)  # the FMU is at t = 1 h, and a successful step ended there
    state = inst.get_state_bytes()
    try:
        inst.step(point, 3600.0)
    except FmuCallError as exc:
        assert exc.status == "Error" and "the state is unchanged" in str(exc), exc
        assert not (math.isfinite(point) and abs(point - 3600.0) <= 1e-9 * 3600.0), exc
        assert inst.get_state_bytes() == state
        assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == 3600.0
        inst.step(3600.0, 3600.0)  # still at its time
    else:
        assert abs(point - 3600.0) <= 1e-9 * 3600.0, point
        assert math.isfinite(inst.fmu.getRealStatus(fmi2LastSuccessfulTime))


# ----- parameters --------------------------------------------------------------------------
def _path(fmu, plant_fmu_path, controller_fmu_path):
    return plant_fmu_path if fmu == "plant" else controller_fmu_path


def _parameters(path, fmu):
    with FmuInstance(path, fmu) as inst:
        return [v for v in inst.description.modelVariables if v.causality == "parameter"]


def _initialised(inst, name, value):
    inst.setup(0.0)
    inst.set({name: value})
    inst.enter_initialization()
    inst.exit_initialization()


@pytest.mark.parametrize("fmu", ["plant", "controller"])
@fuzz
@given(data=st.data())
def test_any_parameter_value_is_accepted_or_refused_by_name(fmu, plant_fmu_path,
                                                            controller_fmu_path, data):
    path = _path(fmu, plant_fmu_path, controller_fmu_path)
    with FmuInstance(path, fmu) as inst:
        reals = _names(inst, "parameter")
        integers = _names(inst, "parameter", "Integer")
        name = data.draw(st.sampled_from(reals + integers))
        value = data.draw(values if name in reals else
                          st.integers(min_value=-2**31, max_value=2**31 - 1))
        declared = inst.variables[name]
        try:
            _initialised(inst, name, value)
        except FmuCallError as exc:
            assert "invalid parameters" in str(exc), exc
            # a value the declaration forbids is refused by name; an allowed one may break
            # a joint condition instead (eq:constants, B0 W̄ of full rank), named as such
            if _forbidden(declared, value):
                assert _names_the_variable(str(exc), name), exc
            assert exc.status == "Error" and not exc.from_log, exc
            with pytest.raises(FmuCallError, match="invalid parameters") as step:
                inst.step(0.0, 86400.0)  # refused with the reason, no crash
            assert step.value.status == "Error", step.value
            return
        try:  # within its range: a day of the default inputs is taken
            inst.step(0.0, 86400.0)
        except FmuCallError as exc:
            # but a day of sub-steps of a tiny max_step is too many: a shorter step is taken
            assert exc.status == "Discard" and name == "max_step", exc
            assert "sub-steps" in str(exc), exc
        else:
            assert np.all(np.isfinite(inst.group(_names(inst, "output")).get()))


def _sensible_value(v):
    """Within +-50 % of the default, clipped into the declared [min, max]."""
    if v.type == "Integer":
        return st.sampled_from(SENSIBLE_INTEGERS[v.name])
    start = float(v.start)
    lo, hi = sorted((0.5 * start, 1.5 * start))
    lo = lo if v.min is None else max(lo, float(v.min))
    hi = hi if v.max is None else min(hi, float(v.max))
    return st.floats(lo, hi)


@pytest.mark.parametrize("fmu", ["plant", "controller"])
@sensible
@given(data=st.data())
def test_sensible_parameter_values_are_accepted(fmu, plant_fmu_path, controller_fmu_path,
                                                data):
    """Every parameter alone within +-50 % of its default initialises, takes effect and
    steps a day with finite outputs; the plant then still balances mass with its beta
    and h. One parameter moves at a time, so eq:constants holds: beta0 / beta is at most
    0.8 * 1.5 or 0.8 / 0.5 = 1.6 < 2, and the SR ratio (6.8e-3 by default) at most 3x."""
    path = _path(fmu, plant_fmu_path, controller_fmu_path)
    v = data.draw(st.sampled_from(_parameters(path, fmu)))
    value = data.draw(_sensible_value(v))
    with FmuInstance(path, fmu) as inst:
        _initialised(inst, v.name, value)  # must not raise
        got = inst.get([v.name])[0] if v.type == "Real" else value
        assert got == value
        outputs = inst.group(_names(inst, "output"))
        inputs = inst.group(_names(inst, "input"))
        if fmu == "plant":
            names = _names(inst, "output")
            u0, (p0, R0) = outputs.get()[names.index("u_mean")], inst.get(
                ["initial_pressure", "background_rate"])
            assert u0 == pytest.approx(p0, rel=1e-12)
            assert outputs.get()[names.index("R_mean")] == pytest.approx(R0, rel=1e-12)
            inputs.set(np.full(inputs.n, -1.0))  # 1 m3/s out of every well
            inst.step(0.0, DAY)
            beta, h = inst.get(["compressibility", "thickness"])
            expected = -inputs.n * DAY / (beta * h * _outline_area_m2())
            assert outputs.get()[names.index("u_mean")] - u0 == pytest.approx(
                expected, rel=1e-9, abs=1e-4)
        else:
            inst.step(0.0, DAY)
        assert np.all(np.isfinite(outputs.get()))


def _forbidden(v, value) -> bool:
    """Non-finite, or outside the declared [min, max] of the modelDescription."""
    return not math.isfinite(value) or (v.min is not None and value < float(v.min)) \
        or (v.max is not None and value > float(v.max))


def _forbidden_value(v):
    """Non-finite, or outside the declared [min, max] of the modelDescription."""
    if v.type == "Integer":
        options = []
        if v.min is not None:
            options.append(st.integers(-2**31, int(v.min) - 1))
        if v.max is not None:
            options.append(st.integers(int(v.max) + 1, 2**31 - 1))
        return st.one_of(options)
    options = [st.sampled_from(NON_FINITE)]
    if v.min is not None:
        lo = float(v.min)
        options.append(st.sampled_from([-1e300, lo - 1.0, np.nextafter(lo, -np.inf)]))
        options.append(st.floats(max_value=lo, exclude_max=True, allow_infinity=False))
    if v.max is not None:
        hi = float(v.max)
        options.append(st.sampled_from([1e300, hi + 1.0, np.nextafter(hi, np.inf)]))
        options.append(st.floats(min_value=hi, exclude_min=True, allow_infinity=False))
    return st.one_of(options)


#: Q_max is validated only when rate_limit = 1 (build_law passes it to the law only
#: then), so with the default rate_limit = 0 a NaN or negative Q_max is accepted: see
#: test_unused_q_max_is_still_validated below.
UNCHECKED_WITH_DEFAULTS = {"Q_max"}


@pytest.mark.parametrize("fmu", ["plant", "controller"])
@sensible
@given(data=st.data())
def test_forbidden_parameter_values_are_refused_naming_the_variable(
        fmu, plant_fmu_path, controller_fmu_path, data):
    path = _path(fmu, plant_fmu_path, controller_fmu_path)
    candidates = [v for v in _parameters(path, fmu) if v.name not in UNCHECKED_WITH_DEFAULTS]
    v = data.draw(st.sampled_from(candidates))
    value = data.draw(_forbidden_value(v))
    with FmuInstance(path, fmu) as inst:
        with pytest.raises(FmuCallError, match="invalid parameters") as refused:
            _initialised(inst, v.name, value)
        assert _names_the_variable(str(refused.value), v.name), refused.value
        with pytest.raises(FmuCallError, match="invalid parameters"):
            inst.step(0.0, DAY)


@pytest.mark.parametrize("value", [math.nan, -1.0])
def test_unused_q_max_is_still_validated(controller_fmu_path, value):
    with FmuInstance(controller_fmu_path, "controller") as inst, \
            pytest.raises(FmuCallError, match="Q_max"):
        _initialised(inst, "Q_max", value)


@pytest.mark.parametrize("fmu, name, value", [
    ("plant", "density_width_scale", 1e300),  # once an OverflowError in width**2
    ("controller", "gain_time_unit", 1e300),  # once an OverflowError in T**2
    ("plant", "diffusivity", 1e135),  # once "Factor is exactly singular" at doStep
    ("plant", "diffusivity", 1e308),  # once a Discard at every doStep: hosts looped
    ("controller", "W[2,1]", math.nan),  # a row n_demand leaves unused
])
def test_huge_parameters_are_refused_by_name_or_stepped(fmu, name, value, plant_fmu_path,
                                                        controller_fmu_path):
    with FmuInstance(_path(fmu, plant_fmu_path, controller_fmu_path), fmu) as inst:
        try:
            _initialised(inst, name, value)
            inst.step(0.0, DAY)
        except FmuCallError as exc:
            assert "invalid parameters" in str(exc) and name in str(exc), exc
