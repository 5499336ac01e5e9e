"""Every FMI 2.0 co-simulation call in every state, through fmpy, for both FMUs.

Allowed calls succeed; a call the standard forbids in that state is refused: the FMU logs
an error naming the call and the state (pythonfmu 0.7 returns fmi2OK or fmi2Discard for
it, see fmi_facade.slave; cosim.fmu_instance turns it into an FmuCallError), and the
instance keeps working: after each case it is reset and runs a valid step.
"""
from __future__ import annotations

import pytest

from cosim.fmu_instance import FmuCallError, FmuInstance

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
FMUS = {
    # name: (output, input, valid parameter change, invalid parameter)
    "plant": ("y_u[1]", "Q[1]", ("thickness", 150.0), ("diffusivity", -1.0)),
    "controller": ("Q[1]", "y_u[1]", ("gamma10", 0.06), ("beta0", 1.0)),
}


@pytest.fixture(scope="module")
def paths(plant_fmu_path, controller_fmu_path):
    return {"plant": plant_fmu_path, "controller": controller_fmu_path}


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


@pytest.mark.parametrize("call", sorted(ALLOWED))
@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("fmu", sorted(FMUS))
def test_call_in_state(paths, fmu, state, call):
    output, input_, parameter, bad = FMUS[fmu]
    with FmuInstance(paths[fmu], fmu) as inst:
        _reach(inst, state, bad)
        before = len(inst.messages)
        if state in ALLOWED[call]:
            _do(inst, call, output, input_, parameter)
        else:
            with pytest.raises(FmuCallError) as err:
                _do(inst, call, output, input_, parameter)
            logged = " ".join(inst.messages[before:])
            assert "not allowed" in logged or "cannot be set" in logged or \
                "invalid parameters" in logged, logged
            assert err.value.messages
        # whatever happened, the instance still works after a reset
        inst.reset()
        inst.setup(0.0)
        inst.enter_initialization()
        inst.exit_initialization()
        inst.step(0.0, 86400.0)
