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

Refusals follow :mod:`fmi_facade.slave`. A non-finite input makes doStep return
fmi2Discard with the state unchanged and a log message naming the input; a command or
nu that would not be finite although the inputs are finite is fmi2Error, the state
unchanged too. An invalid parameter (outside its declared range, or breaking a
condition of the law) is logged at fmi2ExitInitializationMode with status fmi2Error
("invalid parameters: ..." naming it). The instance then enters the error state, and
every later doStep is refused with that reason. A non-finite initial input is logged the
same way at fmi2ExitInitializationMode, and the instance stays in initialization mode.
"""
from __future__ import annotations

import numpy as np

from fmi_facade import kernels
from fmi_facade.slave import StepFailed, TableSlave, all_finite
from reservoir.regions import output_regions

from .configure import build_law
from .kernel import ControllerKernel, supported
from .law import SampledSuperTwisting, stacked_tracking_errors
from .table import controller_table


class SuperTwistingController(TableSlave):
    TABLE = controller_table()
    DIGEST = output_regions().digest
    REGIONS = output_regions()

    @classmethod
    def for_geometry(cls, raw: str | bytes) -> type:
        """This facade for the geometry file whose text is ``raw`` (an FMU built for a
        geometry other than the installed one carries it in its script)."""
        from reservoir.geometry import parse_geometry
        from reservoir.regions import regions_of
        raw = raw.encode("utf-8") if isinstance(raw, str) else raw
        regions = regions_of(parse_geometry(raw))
        return type(cls.__name__, (cls,), {"TABLE": controller_table(regions),
                                           "DIGEST": regions.digest, "REGIONS": regions})

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        t, regions = self.TABLE, self.REGIONS
        self.regions = regions
        groups = {name: t.vrs(name) for name in
                  ("y_u", "y_R", "r_u", "r_R", "D", "Q_ff", "Q", "sigma", "nu",
                            "demand_residual")}
        # slices where the references are consecutive: views, no index arrays per step
        self._groups = groups
        self._vr = {name: t.index_of(vrs) for name, vrs in groups.items()}
        self._parameter_vrs = np.array([i for i, v in enumerate(t.rows)
                                        if v.causality == "parameter"])
        self._input_vrs = t.index_of([vr for g in ("y_u", "y_R", "r_u", "r_R", "D", "Q_ff")
                                      for vr in groups[g]])
        self._limit_vr = t.vr("limit_active")
        self._measured = t.index_of(groups["y_u"] + groups["y_R"])  # [y_u, y_R]
        self._references = t.index_of(groups["r_u"] + groups["r_R"])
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
        self._gamma10, self._R0star = self._p("gamma10"), self._p("R0star")
        # the demand rows in use; the others' residuals report 0
        self._D_used = self.TABLE.index_of(self._groups["D"][:law.n_r])
        self._residual_used = self.TABLE.index_of(self._groups["demand_residual"][:law.n_r])
        self.values[self._vr["demand_residual"]] = 0.0
        step = self.kernel_step("controller_step")
        kernel = None
        if step is not None and supported(law):
            at, g = self.references, self._groups
            vrs = {"inputs": at(self._input_vrs), "y": at(self._measured),
                   "r": at(self._references), "D": at(self._D_used),
                   "Q_ff": g["Q_ff"], "Q": g["Q"], "sigma": g["sigma"], "nu": g["nu"],
                   "residual": at(self._residual_used), "limit": [self._limit_vr]}
            kernel = ControllerKernel(law, self.values, vrs, step)
            kernel.set_scale(self._gamma10, self._R0star)
        self.offer_kernel(kernels.CONTROLLER, kernel)
        self._built_for = key

    # ----- inputs and outputs ---------------------------------------------------------------
    def _samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | str:
        """(sigma, D, Q_ff) from the inputs (Q_ff None when 0), or a message naming the
        first bad input."""
        v = self.values
        if not all_finite(v[self._input_vrs]):
            for group in ("y_u", "y_R", "r_u", "r_R", "D", "Q_ff"):
                vals = v[self._vr[group]]
                bad = np.flatnonzero(~np.isfinite(vals))
                if bad.size:
                    return f"input {group}[{bad[0] + 1}] = {vals[bad[0]]} is not finite"
        sigma = stacked_tracking_errors(v[self._measured], v[self._references], self._gamma10,
                                        self._R0star)
        Q_ff = v[self._vr["Q_ff"]]
        return sigma, v[self._D_used], Q_ff if Q_ff.any() else None

    def _write(self, out) -> None:
        ctrl, v, vr = self.controller, self.values, self._vr
        v[vr["Q"]] = out.Q
        v[vr["sigma"]] = ctrl.sigma
        v[vr["nu"]] = ctrl.nu
        v[self._residual_used] = ctrl.law.W @ out.Q - ctrl.demand
        v[self._limit_vr] = float(out.active)

    def initial_outputs(self) -> None:
        samples = self._samples()
        if isinstance(samples, str):
            self._fail(f"initialization: {samples}")
        out = self.controller.start(*samples)
        if not np.all(np.isfinite(out.Q)):
            self._fail("initialization: the initial command is not finite")
        self._write(out)
        if self.kernel is not None:
            self.kernel.load(self.controller)

    def advance(self, t: float, h: float) -> str | None:
        with np.errstate(all="ignore"):  # extreme inputs overflow: refused below
            return self._advance(h)

    def _advance(self, h: float) -> str | None:
        if self.kernel is not None:
            done = self.kernel.step(h)
            if done == kernels.OK:
                return None
            if done == kernels.BAD_INPUT:
                return self._samples()  # the message naming the input
            return StepFailed("the command or nu would not be finite")
        samples = self._samples()
        if isinstance(samples, str):
            return samples
        ctrl = self.controller
        saved = ctrl.snapshot()
        out = ctrl.step(h, *samples)
        if not (all_finite(out.Q) and all_finite(ctrl.nu)):
            ctrl.restore(saved)
            return StepFailed("the command or nu would not be finite")
        self._write(out)
        return None

    # ----- state ----------------------------------------------------------------------------
    def model_arrays(self) -> dict[str, np.ndarray]:
        return (self.kernel or self.controller).get_state()

    def restore_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        self.controller.set_state(arrays)
        if self.kernel is not None:
            self.kernel.load(self.controller)
