"""The controller's step in C (``fmi_facade/native/controller_kernel.c``), set up from a
:class:`SuperTwistingLaw`: the same arithmetic as :meth:`SampledSuperTwisting.step`, on
state buffers written in place.

Python sets up: the law's matrices (P, W, W^+, the gains) and, for the rate limits, the
wells of each demand row. The kernel steps: it reads the samples from ``values``, and on
success writes Q, sigma, nu, the used rows' demand residuals and limit_active there, and
the new state into :attr:`nu`, :attr:`sigma`, :attr:`demand`, :attr:`feedforward` and
:attr:`flags` ([Q_ff given, limited]).

Only laws whose demand rows share no well have this kernel (:func:`supported`): the
projection onto rows that share wells is scipy's bounded least squares, which stays in
Python.
"""
from __future__ import annotations

import ctypes

import numpy as np

from fmi_facade import kernels

from .law import SampledSuperTwisting, SuperTwistingLaw


def supported(law: SuperTwistingLaw) -> bool:
    """Whether the kernel computes this law: no rate limit, or rows that share no well."""
    return law.Q_max is None or law._limits.rows is not None


class ControllerKernel:
    def __init__(self, law: SuperTwistingLaw, values: np.ndarray, vrs: dict, step):
        """``vrs``: the value references (index arrays) of "inputs" (every input, for
        the finiteness check), "y", "r" (the stacked [y_u, y_R] and [r_u, r_R]), "D" (the
        used rows), "Q_ff", "Q", "sigma", "nu", "residual" (the used rows) and "limit"."""
        assert supported(law)
        self.law, self.values, self._step = law, values, step
        m, n, n_r = law.m, law.n, law.n_r
        keep = kernels.Arrays()
        self.nu, self.sigma, self.demand = np.zeros(m), np.zeros(m), np.zeros(n_r)
        self.feedforward, self.flags = np.zeros(n), np.zeros(2, dtype=np.int64)
        self._work = np.empty(9 * n + 4 * m + 2 * n_r)
        k = self.struct = kernels.ControllerStruct()
        k.m, k.n, k.n_r, k.n_inputs = m, n, n_r, len(vrs["inputs"])
        k.rate_limit = law.Q_max is not None
        k.a1, k.a2, k.Q_max = law.a1, law.a2, law.Q_max or 0.0
        k.P, k.W, k.W_pinv = keep.address(law.P), keep.address(law.W), keep.address(law.W_pinv)
        k.minus_K1, k.minus_K2 = keep.address(-law.K1), keep.address(-law.K2)
        wells = [np.flatnonzero(law.W[r]) for r in range(n_r)]
        k.rows_ptr = keep.index(np.cumsum([0] + [len(on) for on in wells]))
        k.rows_well = keep.index(np.concatenate(wells) if wells else [])
        k.rows_w = keep.address(np.concatenate([law.W[r, on] for r, on in enumerate(wells)])
                                if wells else [])
        k.rows_reach = keep.address([(law.Q_max or 0.0) * np.abs(law.W[r]).sum()
                                     for r in range(n_r)])
        k.values = values.ctypes.data
        for field, name in (("input_vr", "inputs"), ("y_vr", "y"), ("r_vr", "r"),
                            ("D_vr", "D"), ("ff_vr", "Q_ff"), ("Q_vr", "Q"),
                            ("sigma_vr", "sigma"), ("nu_vr", "nu"),
                            ("residual_vr", "residual"), ("limit_vr", "limit")):
            setattr(k, field, keep.index(vrs[name]))
        for field in ("nu", "sigma", "demand", "feedforward", "flags"):
            setattr(k, field, getattr(self, field).ctypes.data)
        k.work = self._work.ctypes.data
        self._keep = keep
        self.pointer = ctypes.addressof(k)

    #: the layout of :meth:`standalone`'s values: inputs, then outputs
    LAYOUT = ("y", "r", "D", "Q_ff", "Q", "sigma", "nu", "residual", "limit")

    @classmethod
    def standalone(cls, law: SuperTwistingLaw, step, gamma10: float, R0star: float):
        """A kernel over its own values, laid out as :data:`LAYOUT` (for the tests and
        benchmarks that run it without an FMU): (kernel, {name: value references})."""
        m, n, n_r = law.m, law.n, law.n_r
        edges = np.cumsum([0, m, m, n_r, n, n, m, m, n_r, 1])
        at = {name: np.arange(a, b) for name, a, b in zip(cls.LAYOUT, edges[:-1], edges[1:])}
        kernel = cls(law, np.zeros(edges[-1]), dict(at, inputs=np.arange(edges[4])), step)
        kernel.set_scale(gamma10, R0star)
        return kernel, at

    def set_scale(self, gamma10: float, R0star: float) -> None:
        """sigma_R = (y_R - r_R) / (gamma10 R*0): the product, formed as the law forms it."""
        self.struct.sigma_R_scale = gamma10 * R0star

    @property
    def steps(self) -> int:
        return self.struct.steps

    def load(self, controller: SampledSuperTwisting) -> None:
        """The buffers from the numpy controller's state (after its start or a restore)."""
        self.nu[:], self.sigma[:], self.demand[:] = controller.nu, controller.sigma, \
            controller.demand
        ff = controller.feedforward
        self.flags[:] = ff is not None, controller.limited
        if ff is not None:
            self.feedforward[:] = ff

    def get_state(self) -> dict[str, np.ndarray]:
        """As :meth:`SampledSuperTwisting.get_state`."""
        state = {"nu": self.nu.copy(), "sigma": self.sigma.copy(),
                 "demand": self.demand.copy(), "limited": np.array(bool(self.flags[1]))}
        if self.flags[0]:
            state["feedforward"] = self.feedforward.copy()
        return state

    def step(self, h: float) -> int:
        return self._step(self.pointer, h)
