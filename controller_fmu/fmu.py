"""FMI 2.0 co-simulation facade of the sampled super-twisting controller.

The facade is thin. :mod:`controller_fmu.table` declares the variables,
:mod:`controller_fmu.law` does the control, and :class:`fmi_facade.slave.TableSlave`
does the FMI plumbing (phases, errors, state blobs).

Timing. The inputs set before ``fmi2DoStep(t, H)`` are the samples at t + H. The
outputs read after it are the command for t + H (direct feedthrough, declared in
ModelStructure):

  * initialization mode: Q(t0) = law(sigma(t0), nu = 0, D(t0)), from the initial inputs,
    so a master can read Q(t0) before the plant's first step;
  * doStep(t, H): nu(t+H) = nu(t) - H K2 ⌈sigma(t)⌋^a2, using the sample held from the
    previous call (forward Euler, sample and hold); then sigma(t+H) and D(t+H) are read
    from the inputs and Q(t+H) = law(sigma(t+H), nu(t+H), D(t+H)) is computed.

A master therefore steps the plant over [t, t+H] with Q(t), sets y(t+H) on the
controller, calls its doStep(t, H) and reads Q(t+H).

Refusals follow :mod:`fmi_facade.slave`. A non-finite input, or a result that would not
be finite, makes doStep return fmi2Discard with the state unchanged and a log message
naming the input. An invalid parameter is logged at fmi2ExitInitializationMode with
status fmi2Error ("invalid parameters: ..." naming the violated condition). The
instance then enters the error state, and every later doStep is discarded with that
reason. A non-finite initial input is logged the same way at
fmi2ExitInitializationMode, and the instance stays in initialization mode.
"""
from __future__ import annotations

import numpy as np

from fmi_facade.slave import TableSlave

from .configure import build_law
from .law import SampledSuperTwisting, tracking_errors
from .nominal import output_regions
from .table import N_R_MAX, controller_table


class SuperTwistingController(TableSlave):
    TABLE = controller_table()
    DIGEST = output_regions().digest

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        t, regions = self.TABLE, output_regions()
        self.regions = regions
        self._vr = {name: np.array(t.vrs(name)) for name in
                    ("y_u", "y_R", "r_u", "r_R", "D", "Q", "sigma", "nu", "demand_residual")}
        self._parameter_vrs = np.array([i for i, v in enumerate(t.rows)
                                        if v.causality == "parameter"])
        self._input_vrs = np.concatenate([self._vr[g] for g in ("y_u", "y_R", "r_u", "r_R", "D")])
        self._built_for: bytes | None = None
        self.controller: SampledSuperTwisting | None = None

    # ----- parameters ---------------------------------------------------------------------
    def _p(self, name: str) -> float:
        return float(self.values[self.TABLE.vr(name)])

    def build(self) -> None:
        key = self.values[self._parameter_vrs].tobytes()
        if key == self._built_for:
            return  # getReal in initialization mode rebuilds on every call
        names = self.TABLE.rows
        law = build_law({names[vr].name: float(self.values[vr]) for vr in self._parameter_vrs},
                        self.regions)
        self.controller = SampledSuperTwisting(law)
        self._built_for = key

    # ----- inputs and outputs ---------------------------------------------------------------
    def _samples(self) -> tuple[np.ndarray, np.ndarray] | str:
        """(sigma, D) from the inputs, or a message naming the first bad input."""
        if not np.isfinite(self.values[self._input_vrs]).all():
            for group in ("y_u", "y_R", "r_u", "r_R", "D"):
                vals = self.values[self._vr[group]]
                bad = np.flatnonzero(~np.isfinite(vals))
                if bad.size:
                    return f"input {group}[{bad[0] + 1}] = {vals[bad[0]]} is not finite"
        v = lambda g: self.values[self._vr[g]]
        sigma = tracking_errors(v("y_u"), v("y_R"), v("r_u"), v("r_R"), self._p("gamma10"),
                                self._p("R0star"))
        D = v("D")[: self.controller.law.n_r]
        return sigma, D

    def _write(self, out) -> None:
        ctrl = self.controller
        law = ctrl.law
        self.values[self._vr["Q"]] = out.Q
        self.values[self._vr["sigma"]] = ctrl.sigma
        self.values[self._vr["nu"]] = ctrl.nu
        residual = np.zeros(N_R_MAX)
        residual[: law.n_r] = law.W @ out.Q - ctrl.demand
        self.values[self._vr["demand_residual"]] = residual
        self.values[self.TABLE.vr("limit_active")] = float(out.active)

    def initial_outputs(self) -> None:
        samples = self._samples()
        if isinstance(samples, str):
            self._fail(f"initialization: {samples}")
        out = self.controller.start(*samples)
        if not np.all(np.isfinite(out.Q)):
            self._fail("initialization: the initial command is not finite")
        self._write(out)

    def advance(self, t: float, h: float) -> str | None:
        samples = self._samples()
        if isinstance(samples, str):
            return samples
        saved = self.controller.get_state()
        out = self.controller.step(h, *samples)
        if not (np.all(np.isfinite(out.Q)) and np.all(np.isfinite(self.controller.nu))):
            self.controller.set_state(saved)
            return "the command or nu would not be finite"
        self._write(out)
        return None

    # ----- state ----------------------------------------------------------------------------
    def model_arrays(self) -> dict[str, np.ndarray]:
        return self.controller.get_state()

    def restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.controller.set_state(arrays)
