"""Bad values into both FMUs through fmpy, found by hypothesis: NaN, +-Inf, denormals and
huge numbers into every input and every parameter, and step sizes that are negative,
zero, not finite or enormous. Each call either succeeds with finite outputs or is
refused with a message; a refused step leaves the state as it was; nothing crashes."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.fmu_instance import FmuCallError, FmuInstance

SPECIAL = [math.nan, math.inf, -math.inf, 5e-324, -5e-324, 2.2e-308, 1e308, -1e308, 0.0,
           -0.0, 1e30, -1e30]
values = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True))
EXAMPLES = 150
fuzz = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


def _names(inst, causality, type_="Real"):
    return [v.name for v in inst.description.modelVariables
            if v.causality == causality and v.type == type_]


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


@fuzz
@given(data=st.data())
def test_any_inputs_are_stepped_or_refused_with_the_state_kept(running, data):
    inst = running
    inputs = inst.group(_names(inst, "input"))
    outputs = inst.group(_names(inst, "output"))
    chosen = data.draw(st.lists(values, min_size=inputs.n, max_size=inputs.n))
    before = outputs.get().copy()
    inputs.set(chosen)
    state = inst.get_state_bytes()  # the whole state, inputs included
    t = inst.clock[0]
    try:
        inst.step(t, 86400.0)
    except FmuCallError as exc:
        assert exc.status == "Discard" and "the state is unchanged" in str(exc)
        assert np.array_equal(outputs.get(), before, equal_nan=True)
        assert inst.get_state_bytes() == state
    else:
        assert np.all(np.isfinite(outputs.get()))
        inst.clock[0] = t + 86400.0


@fuzz
@given(step=st.one_of(st.sampled_from([0.0, -0.0, -1.0, -1e308, math.nan, math.inf,
                                       -math.inf, 1e300, 1e200, 5e-324]),
                      st.floats(allow_nan=True, allow_infinity=True)))
def test_any_step_size_is_taken_or_refused(running, step):
    inst = running
    inst.set_state_bytes(inst.clean)  # the input fuzzing may have left extreme states
    inst.clock[0] = t = 0.0
    inputs = inst.group(_names(inst, "input"))
    inputs.set(np.ones(inputs.n) * (0.0 if inst.name == "plant" else 1e7))
    try:
        inst.step(t, step)
    except FmuCallError as exc:
        assert exc.status == "Discard"
        assert not (math.isfinite(step) and 0 < step <= 1e9 and inst.name == "plant"), exc
    else:
        assert math.isfinite(step) and step > 0
        inst.clock[0] = t + step
    # the instance still works
    inst.step(inst.clock[0], 3600.0)
    inst.clock[0] += 3600.0


@pytest.mark.parametrize("fmu", ["plant", "controller"])
@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_parameter_value_is_accepted_or_refused_by_name(fmu, plant_fmu_path,
                                                            controller_fmu_path, data):
    path = plant_fmu_path if fmu == "plant" else controller_fmu_path
    with FmuInstance(path, fmu) as inst:
        reals = _names(inst, "parameter")
        integers = _names(inst, "parameter", "Integer")
        name = data.draw(st.sampled_from(reals + integers))
        value = data.draw(values if name in reals else
                          st.integers(min_value=-2**31, max_value=2**31 - 1))
        inst.setup(0.0)
        inst.set({name: value})
        inst.enter_initialization()
        try:
            inst.exit_initialization()
        except FmuCallError as exc:
            assert "invalid parameters" in str(exc)
            with pytest.raises(FmuCallError, match="invalid parameters"):
                inst.step(0.0, 86400.0)  # refused with the reason, no crash
            return
        try:
            inst.step(0.0, 86400.0)
        except FmuCallError as exc:
            assert exc.status == "Discard"
        else:
            assert np.all(np.isfinite(inst.group(_names(inst, "output")).get()))
