"""The FMUs step in C inside fmi2DoStep: the layer's account at fmi2Terminate (logging
on) says how many steps ran without entering Python, and a run through the kernel
matches the numpy model, also across a state restore and a new step size."""
from __future__ import annotations

import re

import numpy as np

from cosim.engine.fmu_instance import FmuInstance
from plant_fmu.model import ReservoirModel


def account(instance: FmuInstance) -> tuple[str, int, int]:
    """(stepping path, steps in C, steps) from the layer's line at fmi2Terminate."""
    for m in instance.messages:
        found = re.search(r"stepping path (.+?): (\d+) of (\d+) steps ran in C", m)
        if found:
            return found.group(1), int(found.group(2)), int(found.group(3))
    raise AssertionError(f"no stepping account in {instance.messages}")


def started(path, name):
    f = FmuInstance(path, name)
    f.call("fmi2SetupExperiment", f.fmu.setupExperiment, None, 0.0)
    f.call("fmi2EnterInitializationMode", f.fmu.enterInitializationMode)
    f.call("fmi2ExitInitializationMode", f.fmu.exitInitializationMode)
    f.stepping = True
    return f


def test_plant_steps_run_in_c_and_equal_the_model(plant_fmu_path):
    model = ReservoirModel()
    f = started(plant_fmu_path, "plant")
    q = [f.vr(f"Q[{j + 1}]") for j in range(model.n_wells)]
    out = [f.vr(n) for n in model.output_names()]
    rng = np.random.default_rng(0)
    t, steps = 0.0, [86400.0] * 10 + [3 * 86400.0] * 10  # a new step size halfway
    saved = None
    for k, H in enumerate(steps):
        Q = rng.normal(0, 30, model.n_wells)
        f.fmu.setReal(q, list(Q))
        f.call("fmi2DoStep", f.fmu.doStep, t, H)
        model.step(Q, H)
        t += H
        got, want = np.array(f.fmu.getReal(out)), model.last_outputs
        assert np.max(np.abs(got - want)) <= 1e-11 * np.max(np.abs(want))
        if k == 14:
            saved, at, then = f.fmu.getFMUstate(), t, []
        if k > 14:
            then.append(got)
    # the restored state continues bit for bit, in C
    f.fmu.setFMUstate(saved)
    rng = np.random.default_rng(0)
    for _ in range(15):
        rng.normal(0, 30, model.n_wells)
    t = at
    for k, H in enumerate(steps[15:]):
        f.fmu.setReal(q, list(rng.normal(0, 30, model.n_wells)))
        f.call("fmi2DoStep", f.fmu.doStep, t, H)
        t += H
        assert np.array(f.fmu.getReal(out)).tobytes() == then[k].tobytes()
    f.fmu.freeFMUstate(saved)
    f.close()
    path, in_c, total = account(f)
    # Python took the first step of each step size (it factorises, then calls the
    # kernel itself); the layer every other one, after the restore too
    assert path == "C kernel" and total == 25 and in_c == 23


def test_controller_steps_run_in_c(controller_fmu_path):
    f = started(controller_fmu_path, "controller")
    for k in range(30):
        f.call("fmi2DoStep", f.fmu.doStep, k * 86400.0, 86400.0)
    f.close()
    assert account(f) == ("C kernel", 30, 30)
