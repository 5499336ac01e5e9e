"""Every FMI 2.0 co-simulation call in every state, through fmpy, for both FMUs.

Allowed calls succeed; a call the standard forbids in that state is refused: it returns
fmi2Error (never fmi2OK with a logged error, nor fmi2Discard: the FMU's C layer maps the
slave's refusal to the status, see fmi_facade.slave), the FMU logs an error naming the
call and the state, and the instance keeps working: after each case it is reset and runs
a valid step.
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim.engine.fmu_instance import FmuCallError, FmuInstance

STATES = ("instantiated", "initialization", "step", "terminated", "error")
# FMI 2.0 section 4.2.4, co-simulation state machine (our "step" is stepComplete or
# stepFailed; "error" follows invalid parameters at fmi2ExitInitializationMode).
ALLOWED = {
    "setup_experiment": {"instantiated"},
    "enter_initialization": {"instantiated"},
    "exit_initialization": {"initialization"},
    "do_step": {"step"},
    "terminate": {"step"},
    "get_output": {"initialization", "step", "terminated", "error"},
    "set_input": {"instantiated", "initialization", "step"},
    "set_parameter": {"instantiated", "initialization"},
    "get_state": set(STATES),
    "serialize_state": set(STATES),
    "reset": set(STATES),
}
#: the FMI function each case calls, which the refusal must name
FMI_FUNCTION = {
    "setup_experiment": "fmi2SetupExperiment",
    "enter_initialization": "fmi2EnterInitializationMode",
    "exit_initialization": "fmi2ExitInitializationMode",
    "do_step": "fmi2DoStep",
    "terminate": "fmi2Terminate",
    "get_output": "fmi2GetReal",
    "set_input": "fmi2SetReal",
    "set_parameter": "fmi2SetReal",
}
FMUS = {
    # name: (output, input, valid parameter change, invalid parameter)
    "plant": ("y_u[1]", "Q[1]", ("thickness", 150.0), ("diffusivity", -1.0)),
    "controller": ("Q[1]", "y_u[1]", ("gamma10", 0.06), ("beta0", 1.0)),
}


@pytest.fixture(scope="module")
def paths(plant_fmu_path, controller_fmu_path):
    return {"plant": plant_fmu_path, "controller": controller_fmu_path}


def _outputs(inst: FmuInstance):
    return inst.get([v.name for v in inst.description.modelVariables
                     if v.causality == "output" and v.type == "Real"])


def _valid_run(inst: FmuInstance):
    """Start values, initialization and one day: the outputs."""
    inst.setup(0.0)
    inst.enter_initialization()
    inst.exit_initialization()
    inst.step(0.0, 86400.0)
    return _outputs(inst)


@pytest.fixture(scope="module")
def fresh(paths):
    """What a new instance gives for the valid run: fmi2Reset must return to exactly this
    (FMI 2.0: the state after fmi2Instantiate, start values included)."""
    out = {}
    for fmu, path in paths.items():
        with FmuInstance(path, fmu) as inst:
            out[fmu] = _valid_run(inst)
    return out


def _reach(inst: FmuInstance, state: str, bad_parameter) -> None:
    if state == "instantiated":
        return
    inst.setup(0.0)
    if state == "error":
        inst.set({bad_parameter[0]: bad_parameter[1]})
    inst.enter_initialization()
    if state == "initialization":
        return
    if state == "error":
        with pytest.raises(FmuCallError, match="invalid parameters"):
            inst.exit_initialization()
        return
    inst.exit_initialization()
    if state == "terminated":
        inst.call("fmi2Terminate", inst.fmu.terminate)


def _do(inst: FmuInstance, call: str, output: str, input_: str, parameter) -> None:
    f = inst.fmu
    actions = {
        "setup_experiment": lambda: inst.setup(0.0),
        "enter_initialization": inst.enter_initialization,
        "exit_initialization": inst.exit_initialization,
        "do_step": lambda: inst.step(0.0, 86400.0),
        "terminate": lambda: inst.call("fmi2Terminate", f.terminate),
        "get_output": lambda: inst.get([output]),
        "set_input": lambda: inst.set({input_: 1.0}),
        "set_parameter": lambda: inst.set({parameter[0]: parameter[1]}),
        "get_state": lambda: inst.call("fmi2GetFMUstate",
                                       lambda: f.freeFMUstate(f.getFMUstate())),
        "serialize_state": inst.get_state_bytes,
        "reset": inst.reset,
    }
    actions[call]()


def _names_state(logged: str, state: str) -> bool:
    if state == "instantiated" and "before fmi2EnterInitializationMode" in logged:
        return True  # fmi2GetReal before initialization: the state by the call it awaits
    return f"in the {state} state" in logged


@pytest.mark.parametrize("call", sorted(ALLOWED))
@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("fmu", sorted(FMUS))
def test_call_in_state(paths, fresh, fmu, state, call):
    output, input_, parameter, bad = FMUS[fmu]
    with FmuInstance(paths[fmu], fmu) as inst:
        _reach(inst, state, bad)
        before = len(inst.messages)
        if state in ALLOWED[call]:
            _do(inst, call, output, input_, parameter)  # raises if the FMU logs an error
        else:
            with pytest.raises(FmuCallError) as err:
                _do(inst, call, output, input_, parameter)
            # refused by the FMU with the status the call returned, fmi2Error
            assert err.value.status == "Error" and not err.value.from_log, err.value
            logged = " ".join(inst.messages[before:])
            assert FMI_FUNCTION[call] in logged and _names_state(logged, state), logged
            if call.startswith("set_"):  # which variable, and why it cannot be set now
                name = input_ if call == "set_input" else parameter[0]
                assert f"variable {name} " in logged and "cannot be set" in logged, logged
            if state == "error" and call == "do_step":  # and why it is in that state
                reason = logged.partition("invalid parameters: ")[2]
                assert bad[0] in reason, logged
            assert err.value.messages
        # whatever happened, a reset gives back a fresh instance: the same outputs, bit for
        # bit, as a new instance for the same valid run
        inst.reset()
        assert np.array_equal(_valid_run(inst), fresh[fmu])
