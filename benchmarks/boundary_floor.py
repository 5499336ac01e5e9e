"""The floor of the FMU boundary with pythonfmu: what a closed-loop step costs through two
FMUs whose Python slaves do nothing, against issue 14's target of 15 us for ours.

A step of ``cosim run`` makes six calls per step into two FMUs: set the inputs, fmi2DoStep,
get the outputs, on each. Our C layer serves the gets and sets from a buffer without
Python (docs/design.md); fmi2DoStep always goes through pythonfmu's C++ wrapper into the
Python slave's ``do_step``. This script builds, in a temporary folder, an FMU with
pythonfmu alone whose slave has one Real input and one output and a ``do_step`` that
returns True, and times from this process, with the master's raw ctypes calls
(cosim.engine.compat.raw_function, preallocated arrays):

  * fmi2DoStep of the empty slave (the least a Python-stepped FMU costs a step);
  * fmi2GetReal of one value from the empty slave (pythonfmu's own path, with the GIL and
    Python lists; ours serves it in C);
  * a bare ctypes call into C that does nothing Python-side (libc ``labs``): the cost of
    each of the six calls before any FMU code runs.

The floor of a closed-loop step is then 2 x doStep + 4 x the bare call (our gets and
sets) and is printed beside the target. Then, for comparison, our plant FMU at level 0
(set Q, fmi2DoStep, get the outputs, as the master does them) against the pure model's
step in the same process, with the served set and get timed alone.

    python benchmarks/boundary_floor.py [--steps 20000] [--repeat 5] [--fmus fmus]
"""
from __future__ import annotations

import argparse
import ctypes
import statistics
import tempfile
import textwrap
from pathlib import Path

from all import median, per_call  # this folder's timing helpers (benchmarks/all.py)

SLAVE = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Real


    class EmptySlave(Fmi2Slave):
        """One Real input, one Real output, a step that does nothing."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.x = 0.0
            self.y = 0.0
            self.register_variable(Real("x", causality=Fmi2Causality.input))
            self.register_variable(Real("y", causality=Fmi2Causality.output))

        def do_step(self, current_time, step_size):
            return True
''')


def main(argv=None) -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--steps", type=int, default=20000)
    a.add_argument("--repeat", type=int, default=5)
    a.add_argument("--fmus", type=Path, default=Path("fmus"))
    args = a.parse_args(argv)
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from pythonfmu import FmuBuilder

    from cosim.engine.compat import raw_function
    with tempfile.TemporaryDirectory(prefix="boundary_floor_") as tmp:
        script = Path(tmp) / "EmptySlave.py"
        script.write_text(SLAVE)
        fmu = FmuBuilder.build_FMU(script, dest=Path(tmp) / "EmptySlave.fmu")
        md = read_model_description(str(fmu))
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), Path(tmp) / "x"),
                          modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="empty")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        component = slave.component
        do_step, get_real = raw_function(slave, "fmi2DoStep"), raw_function(slave, "fmi2GetReal")
        y = next(v.valueReference for v in md.modelVariables if v.name == "y")
        vrs, values = (ctypes.c_uint * 1)(y), (ctypes.c_double * 1)()
        clock = [0.0]

        def step():
            do_step(component, clock[0], 1.0, 1)
            clock[0] += 1.0
        labs = ctypes.CDLL(None).labs
        labs.argtypes, labs.restype = [ctypes.c_long], ctypes.c_long
        t_step = median(lambda: per_call(step, args.steps), args.repeat)
        t_get = median(lambda: per_call(lambda: get_real(component, vrs, 1, values),
                                        args.steps), args.repeat)
        t_bare = median(lambda: per_call(lambda: labs(-1), args.steps), args.repeat)
        slave.terminate()
        slave.freeInstance()
    floor = 2 * t_step + 4 * t_bare
    print(f"pythonfmu's empty slave, us a call (median of {args.repeat} x {args.steps}): "
          f"fmi2DoStep {t_step * 1e6:.2f}, fmi2GetReal of one value {t_get * 1e6:.2f}; "
          f"a bare ctypes call {t_bare * 1e6:.2f}")
    print(f"floor of a closed-loop step through two Python-stepped FMUs (2 doStep + 4 served "
          f"get/set): {floor * 1e6:.1f} us, against the target of 15 us for the whole boundary")
    ours(args)


def ours(args) -> None:
    """Our plant FMU's step against the pure model's, in this process."""
    import numpy as np
    from threadpoolctl import threadpool_limits

    from cosim.engine.fmu_instance import FmuInstance
    from plant_fmu.model import ReservoirModel
    day = 86400.0
    plant = FmuInstance(args.fmus / "ReservoirPlant.fmu", "plant")
    plant.setup(0.0)
    plant.enter_initialization()
    plant.exit_initialization()
    variables = plant.description.modelVariables
    Q = plant.group([v.name for v in variables if v.name.startswith("Q[")])
    y = plant.group([v.name for v in variables if v.causality == "output"])
    Q.array[:] = -3.0
    model = ReservoirModel()
    Q_pure = np.full(model.n_wells, -3.0)
    clock = [0.0]

    def through_fmu():
        Q.set()
        plant.step(clock[0], day)
        clock[0] += day
        y.get()
    n = args.steps // 10
    with threadpool_limits(limits=1, user_api="blas"):  # as simulate() runs them
        # interleaved, so that a slow spell hits all three
        runs = [(per_call(through_fmu, n), per_call(lambda: model.step(Q_pure, day), n),
                 per_call(lambda: (Q.set(), y.get()), n)) for _ in range(args.repeat)]
    plant.close()
    fmu, pure, exchange = (statistics.median(r[i] for r in runs) * 1e6 for i in range(3))
    print(f"our plant FMU at level 0, us a step: set Q + fmi2DoStep + get y {fmu:.1f}, the "
          f"pure (numpy) model {pure:.1f}: "
          + (f"{fmu - pure:.1f} above it, of which the served set and get {exchange:.1f} and "
             f"fmi2DoStep's path {fmu - pure - exchange:.1f}" if fmu >= pure else
             f"{pure - fmu:.1f} below it (fmi2DoStep runs the C kernel), of which the served "
             f"set and get {exchange:.1f}"))


if __name__ == "__main__":
    main()
