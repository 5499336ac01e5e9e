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
terminated and freed by its owner (:class:`cosim.fmu_instance.FmuInstance`) whatever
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
    widens the error band (measured in the README), and both FMUs here are cheap.
External inputs (references and demand) are the scenario's samples at t_k+1 in both.

Speed: every exchange is one fmi2GetReal or fmi2SetReal on preallocated ctypes arrays
(:class:`cosim.fmu_instance.RealGroup`); the rows go to a :class:`cosim.results.Trace`.
"""
from __future__ import annotations

import numpy as np

from . import connections as wiring
from .fmu_instance import FmuInstance, RealGroup
from .results import Trace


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


class Master:
    """``instances`` in stepping order; ``external`` the inputs the scenario feeds."""

    def __init__(self, instances: dict[str, FmuInstance], connections: list[wiring.Connection],
                 external: list[str], ordering: str = "gauss-seidel"):
        if ordering not in ("gauss-seidel", "jacobi"):
            raise ValueError(f"ordering must be gauss-seidel or jacobi, got {ordering!r}")
        variables = {name: inst.variables for name, inst in instances.items()}
        wiring.check(connections, external, variables)
        self.instances, self.ordering, self.external = instances, ordering, list(external)
        inputs = {name: [] for name in instances}
        for target in [c.target for c in connections] + self.external:
            inst, var = wiring.split(target)
            inputs[inst].append(var)
        self.outputs = {name: [v.name for v in inst.description.modelVariables
                               if v.causality == "output" and v.type == "Real"]
                        for name, inst in instances.items()}
        self.ports = {name: _Port(inst, inputs[name], self.outputs[name])
                      for name, inst in instances.items()}
        for c in connections:
            (si, sv), (ti, tv) = wiring.split(c.source), wiring.split(c.target)
            self.ports[ti].sources.append((np.array([inputs[ti].index(tv)]), self.ports[si]
                                           .outputs.array, np.array([self.outputs[si].index(sv)])))
        for port in self.ports.values():  # one fancy-index copy per source instance
            port.sources = _merge(port.sources)
        for name in instances:
            own = [(inputs[name].index(wiring.split(e)[1]), k)
                   for k, e in enumerate(self.external) if wiring.split(e)[0] == name]
            if own:
                self.ports[name].external = (np.array([d for d, _ in own]),
                                             np.array([k for _, k in own]))

    @property
    def columns(self) -> list[str]:
        """The trace's columns: time, every output of every instance, the external inputs."""
        return ["time"] + [f"{n}.{v}" for n, vs in self.outputs.items() for v in vs] \
            + self.external

    # ----- start-up -------------------------------------------------------------------------
    def initialize(self, t0: float, stop: float, parameters: dict[str, dict[str, float]],
                   external0: np.ndarray, states: dict[str, bytes] | None = None) -> None:
        states = states or {}
        for inst in self.instances.values():
            inst.setup(t0, stop)
        for name, inst in self.instances.items():
            inst.set(parameters.get(name, {}))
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
        for inst in self.instances.values():
            inst.setup(t0, stop)
        for name, inst in self.instances.items():
            inst.set(parameters.get(name, {}))
        for name, inst in self.instances.items():
            inst.enter_initialization()
            inst.exit_initialization()
            inst.set_state_bytes(states[name])
        for port in self.ports.values():
            port.outputs.get()

    def states(self) -> dict[str, bytes]:
        return {name: inst.get_state_bytes() for name, inst in self.instances.items()}

    # ----- stepping -------------------------------------------------------------------------
    def run(self, t0: float, step: float, n_steps: int, external: np.ndarray, trace: Trace,
            progress=None, first: int = 0, checkpoint=None) -> None:
        """Steps first+1..n_steps; ``external[k]`` is the scenario's sample at t_k (row 0
        is the initial point). Row k of the trace is the state at t_k; a run from
        ``first`` > 0 continues one that has recorded rows 0..first.
        ``checkpoint = (every, callback)`` calls ``callback(k)`` after row k when k is a
        multiple of ``every``."""
        ports = list(self.ports.values())
        n_out = [p.outputs.n for p in ports]
        slices, start = [], 1
        for n in n_out:
            slices.append(slice(start, start + n))
            start += n
        ext_slice = slice(start, start + external.shape[1])
        arrays = [p.outputs.array for p in ports]

        def record(k: int) -> None:
            row = trace.row()
            row[0] = k * step
            for s, a in zip(slices, arrays):
                row[s] = a
            row[ext_slice] = external[k]

        if first == 0:
            record(0)
        jacobi = self.ordering == "jacobi"
        report = max(1, n_steps // 200)
        every, save = checkpoint or (0, None)
        for k in range(first, n_steps):
            t = t0 + k * step
            ext = external[k + 1]
            if jacobi:
                for p in ports:
                    if p.inputs is not None:
                        p.fill(ext)
                        p.push()
                for p in ports:
                    p.instance.step(t, step)
                for p in ports:
                    p.outputs.get()
            else:
                for p in ports:
                    if p.inputs is not None:
                        p.fill(ext)
                        p.push()
                    p.instance.step(t, step)
                    p.outputs.get()
            record(k + 1)
            if every and (k + 1) % every == 0 and k + 1 < n_steps:
                save(k + 1)
            if progress and (k + 1) % report == 0:
                progress(k + 1, n_steps)


def _merge(sources):
    """Group connections by source array: one fancy-index copy per source instance."""
    groups: dict[int, tuple[list, np.ndarray, list]] = {}
    for dst, src, idx in sources:
        g = groups.setdefault(id(src), ([], src, []))
        g[0].extend(dst.tolist())
        g[2].extend(idx.tolist())
    return [(np.array(d), s, np.array(i)) for d, s, i in groups.values()]
