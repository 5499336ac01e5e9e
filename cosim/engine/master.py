"""Fixed-step co-simulation master over FMI 2.0 co-simulation FMUs (fmpy, low-level calls).

Start-up, in the FMI 2.0 order:
  1. fmi2SetupExperiment(t0) on every instance;
  2. parameters (start values);
  3. fmi2EnterInitializationMode;
  4. an instance with a saved state (the plant after its spin-up) leaves initialization
     and gets the state with fmi2SetFMUstate. A restored state is an initialised state,
     and FMI 2.0 allows setting it once initialization is done; its outputs are what the
     others see in the initial exchange;
  5. the initial exchange, in the stepping order, twice: each instance's inputs are set
     from its sources and its outputs are read. Two passes are exact when the first
     instance's outputs do not depend on its inputs (the plant declares no direct
     feedthrough), so the controller sees y(t0) and the plant gets Q(t0);
  6. fmi2ExitInitializationMode on the others.
Stepping: t_k = t0 + k H with integer k (never accumulated). Every instance is
terminated and freed by its owner (:class:`cosim.engine.fmu_instance.FmuInstance`) whatever
happens.

Orderings, for the plant-controller loop (the controller reads its inputs as the
samples at the end of its step, see ``controller_fmu.fmu``):
  * ``gauss-seidel`` (default): the plant steps [t_k, t_k+1] with Q_k, then the
    controller gets y(t_k+1) and returns Q_k+1. The command applied over an interval
    comes from the measurement at its start: the sampled loop of the paper's law, with
    the zero-order hold as its only delay (H/2 on average);
  * ``jacobi``: every instance gets the values of t_k, then all step. The controller
    then sees y(t_k) where Gauss-Seidel gives y(t_k+1), so Q_k+1 = law(y_k): one more
    sample of delay (H). The instances could step in parallel, but the extra delay
    widens the error band (measured in docs/research.md), and both FMUs here are cheap.
External inputs (references and demand) are the scenario's samples at t_k+1 in both.

The same master runs the plant alone with the well rates as its external input (the
spin-up, the uncontrolled baseline and the history scenario), on a :class:`Grid` whose
last step may be shortened.

Observers (:mod:`cosim.results.observers`) see every row; :meth:`Master.export_state` and
:meth:`Master.import_state` move the instances' states in and out (checkpoints, the
spin-up handed to the scenario's plant). Speed: every exchange is one fmi2GetReal or
fmi2SetReal on preallocated ctypes arrays (:class:`cosim.engine.fmu_instance.RealGroup`).
"""

# Over 300 lines, for a reason: the stepper's precomputed calls, the ports they read and
# write and the master's start-up, step and state export share one buffer layout; apart,
# each would reach into the others' indices.

from __future__ import annotations

import numpy as np

from fmi_facade.variables import index_of

from . import connections as wiring
from .fmu_instance import FmuInstance, RealGroup
from ..results.observers import Dispatch


class _Port:
    """One instance's inputs and outputs as two groups, and where its inputs come from."""

    def __init__(self, instance: FmuInstance, inputs: list[str], outputs: list[str]):
        self.instance = instance
        self.inputs: RealGroup | None = instance.group(inputs) if inputs else None
        self.outputs = instance.group(outputs)
        self.sources: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # dst, src, idx
        self.external: tuple[np.ndarray, np.ndarray] | None = None  # dst idx, ext columns

    def fill(self, external_row: np.ndarray) -> None:
        a = self.inputs.array
        for dst, src, idx in self.sources:
            a[dst] = src[idx]
        if self.external is not None:
            a[self.external[0]] = external_row[self.external[1]]

    def push(self) -> None:
        self.inputs.set()


class _Stepper:
    """One instance's share of a step as one call, its FMI functions bound to their
    arguments beforehand (the ctypes arrays of its groups): what the loop pays a step
    besides the FMUs' own work is a Python call an instance and the FMI calls. Each call
    is checked as :meth:`FmuInstance.fast` checks it (a status worse than Warning, or an
    error logged under OK)."""

    __slots__ = ("instance", "sources", "external", "array", "set", "do_step", "get",
                 "messages")

    def __init__(self, port: _Port):
        self.instance, self.sources, self.external = port.instance, port.sources, port.external
        self.array = port.inputs.array if port.inputs is not None else None
        self.set = port.inputs.bound("fmi2SetReal") if port.inputs is not None else None
        self.get = port.outputs.bound("fmi2GetReal")
        self.do_step = self.instance.bound("fmi2DoStep")
        self.messages = self.instance.messages

    def push(self, ext) -> None:
        a, messages = self.array, self.messages
        for dst, src, idx in self.sources:
            a[dst] = src[idx]
        if self.external is not None:
            a[self.external[0]] = ext[self.external[1]]
        before = len(messages)
        status = self.set()
        if status > 1 or len(messages) != before:
            self.instance._check("fmi2SetReal", status, before)

    def step(self, t: float, h: float) -> None:
        messages = self.messages
        before = len(messages)
        status = self.do_step(t, h, 1)  # noSetFMUStatePriorToCurrentPoint = fmi2True
        if status > 1 or len(messages) != before:
            self.instance._check("fmi2DoStep", status, before)

    def pull(self) -> None:
        messages = self.messages
        before = len(messages)
        status = self.get()
        if status > 1 or len(messages) != before:
            self.instance._check("fmi2GetReal", status, before)

    def __call__(self, t: float, h: float, ext) -> None:
        """Gauss-Seidel: inputs, step, outputs."""
        if self.array is not None:
            self.push(ext)
        self.step(t, h)
        self.pull()


class Master:
    """``instances`` in stepping order; ``external`` the inputs the scenario feeds."""

    def __init__(self, instances: dict[str, FmuInstance], connections: list[wiring.Connection],
                 external: list[str], ordering: str = "gauss-seidel",
                 record_external: bool = True):
        if ordering not in ("gauss-seidel", "jacobi"):
            raise ValueError(f"ordering must be gauss-seidel or jacobi, got {ordering!r}")
        variables = {name: inst.variables for name, inst in instances.items()}
        wiring.check(connections, external, variables)
        self.instances, self.ordering, self.external = instances, ordering, list(external)
        self.record_external = record_external
        inputs = {name: [] for name in instances}
        for target in [c.target for c in connections] + self.external:
            inst, var = wiring.split(target)
            inputs[inst].append(var)
        self.output_names = {name: [v.name for v in inst.description.modelVariables
                               if v.causality == "output" and v.type == "Real"]
                        for name, inst in instances.items()}
        self.ports = {name: _Port(inst, inputs[name], self.output_names[name])
                      for name, inst in instances.items()}
        for c in connections:
            (si, sv), (ti, tv) = wiring.split(c.source), wiring.split(c.target)
            self.ports[ti].sources.append((np.array([inputs[ti].index(tv)]), self.ports[si]
                                           .outputs.array, np.array([self.output_names[si].index(sv)])))
        for port in self.ports.values():  # one fancy-index copy per source instance
            port.sources = _merge(port.sources)
        for name in instances:
            own = [(inputs[name].index(wiring.split(e)[1]), k)
                   for k, e in enumerate(self.external) if wiring.split(e)[0] == name]
            if own:
                self.ports[name].external = (index_of([d for d, _ in own]),
                                             index_of([k for _, k in own]))

    @property
    def columns(self) -> list[str]:
        """The rows' columns: time, every output of every instance, the external inputs
        (unless ``record_external`` is False)."""
        return ["time"] + [f"{n}.{v}" for n, vs in self.output_names.items() for v in vs] \
            + (self.external if self.record_external else [])

    @property
    def units(self) -> list[str]:
        out = ["s"]
        for c in self.columns[1:]:
            inst, var = wiring.split(c)
            out.append(self.instances[inst].variables[var].unit or "1")
        return out

    # ----- start-up -------------------------------------------------------------------------
    def initialize(self, t0: float, stop: float, parameters: dict[str, dict[str, float]],
                   external0: np.ndarray, states: dict[str, bytes] | None = None) -> None:
        states = states or {}
        self._setup(t0, stop, parameters)
        for inst in self.instances.values():
            inst.enter_initialization()
        for name, blob in states.items():
            self.instances[name].exit_initialization()
            self.instances[name].set_state_bytes(blob)
        for _ in range(2):
            for port in self.ports.values():
                if port.inputs is not None:
                    port.fill(external0)
                    port.push()
                port.outputs.get()
        for name, inst in self.instances.items():
            if name not in states:
                inst.exit_initialization()
        for port in self.ports.values():
            port.outputs.get()

    def restore(self, t0: float, stop: float, parameters: dict[str, dict[str, float]],
                states: dict[str, bytes]) -> None:
        """Start every instance from a checkpoint: initialise, then fmi2SetFMUstate."""
        self._setup(t0, stop, parameters)
        for inst in self.instances.values():
            inst.enter_initialization()
            inst.exit_initialization()
        self.import_state(states)

    def _setup(self, t0: float, stop: float, parameters: dict[str, dict[str, float]]) -> None:
        """fmi2SetupExperiment on every instance, then its parameters (FMI 2.0's order)."""
        for inst in self.instances.values():
            inst.setup(t0, stop)
        for name, inst in self.instances.items():
            inst.set(parameters.get(name, {}))

    def export_state(self) -> dict[str, bytes]:
        """Every instance's state, serialised (fmi2GetFMUstate + fmi2SerializeFMUstate)."""
        return {name: inst.get_state_bytes() for name, inst in self.instances.items()}

    def import_state(self, states: dict[str, bytes]) -> None:
        """Set the instances named in ``states`` to those states and read their outputs."""
        for name, blob in states.items():
            self.instances[name].set_state_bytes(blob)
        for port in self.ports.values():
            port.outputs.get()

    def outputs(self, name: str) -> np.ndarray:
        """The last outputs read from instance ``name`` (the master's own buffer)."""
        return self.ports[name].outputs.array

    # ----- stepping -------------------------------------------------------------------------
    def simulate(self, grid: Grid, external: np.ndarray, dispatch: Dispatch,
                 first: int = 0) -> None:
        """Steps first+1..n of ``grid``; ``external[k]`` is fed before the step that ends
        at t_k (row 0 at initialization). Row k to the observers is the state at t_k; a
        run from ``first`` > 0 continues one whose rows 0..first were delivered."""
        ports = list(self.ports.values())
        slices, start = [], 1
        for p in ports:
            slices.append(slice(start, start + p.outputs.n))
            start += p.outputs.n
        ext_slice = slice(start, start + external.shape[1]) if self.record_external else None
        arrays = list(zip(slices, [p.outputs.array for p in ports]))
        times, _, steps = grid.lists()
        dispatch.known = [(0, np.asarray(grid.offsets, float))]
        if ext_slice is not None:
            dispatch.known.append((ext_slice, external))

        def record(k: int) -> None:
            row = dispatch.row(k)
            for s, a in arrays:
                row[s] = a
            dispatch.emit(k, times[k], self)

        if not dispatch.observers:  # nobody takes the rows (a spin-up): none are made
            def record(k: int) -> None:
                pass

        if first == 0:
            record(0)
        steppers = [_Stepper(p) for p in ports]
        if self.ordering == "jacobi":
            for k in range(first, grid.n):
                t, h = times[k], steps[k]
                ext = external[k + 1]
                for s in steppers:
                    if s.array is not None:
                        s.push(ext)
                for s in steppers:
                    s.step(t, h)
                for s in steppers:
                    s.pull()
                record(k + 1)
        else:
            for k in range(first, grid.n):
                t, h = times[k], steps[k]
                ext = external[k + 1]
                for s in steppers:
                    s(t, h, ext)
                record(k + 1)


class Grid:
    """Communication points t_k, k = 0..n, and the steps between them.

    ``Grid.uniform(t0, H, n)`` gives t_k = t0 + k H with integer k (never accumulated)
    and every step exactly H; ``Grid(times)`` any increasing points (the spin-up's last
    step is shortened to land on the scenario's start)."""

    def __init__(self, times, offsets=None, steps=None):
        self.times = np.asarray(times, float)
        self.n = len(self.times) - 1
        self.offsets = self.times - self.times[0] if offsets is None else offsets
        self.steps = np.diff(self.times) if steps is None else steps

    @classmethod
    def uniform(cls, t0: float, step: float, n: int) -> "Grid":
        k = np.arange(n + 1)
        return cls(t0 + k * step, k * step, np.full(n, float(step)))

    @property
    def t0(self) -> float:
        return float(self.times[0])

    def lists(self):
        """Python floats: indexing a list is cheaper than a numpy scalar in the loop."""
        return self.times.tolist(), np.asarray(self.offsets).tolist(), \
            np.asarray(self.steps).tolist()


def _merge(sources):
    """Group connections by source array: one fancy-index copy per source instance."""
    groups: dict[int, tuple[list, np.ndarray, list]] = {}
    for dst, src, idx in sources:
        g = groups.setdefault(id(src), ([], src, []))
        g[0].extend(dst.tolist())
        g[2].extend(idx.tolist())
    return [(index_of(d), s, index_of(i)) for d, s, i in groups.values()]
