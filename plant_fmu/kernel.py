"""The plant's step in C (``fmi_facade/native/plant_kernel.c``), set up from a
:class:`ReservoirModel`: the same arithmetic as :meth:`ReservoirModel.step`, on state
buffers written in place.

Python sets up: the matrices of the model, the LU factors of M + dt c K for the step
size in use (:meth:`PlantKernel.prepare`, once per step size) and the state. The kernel
steps: it reads Q from ``values`` at ``q_vr``, and on success writes the outputs (the
model's :meth:`~ReservoirModel.outputs`, in order) at ``out_vr`` and the new state into
:attr:`u`, :attr:`R`, :attr:`counted` (events, then each region's share) and
:attr:`node_events`.
"""
from __future__ import annotations

import ctypes

import numpy as np

from fmi_facade import kernels

from .diffusion import sparse_lu
from .model import LIMIT_OUTPUTS, NEGLIGIBLE_STEP, PlantState, ReservoirModel


class PlantKernel:
    def __init__(self, model: ReservoirModel, values: np.ndarray, q_vr, out_vr, step):
        self.model, self.values, self._step = model, values, step
        d, p, keep = model.disc, model.params, kernels.Arrays()
        n, n_wells = d.n_nodes, model.n_wells
        n_counted = model._of_R.shape[0] - 1
        n_out = model.limits_index + len(LIMIT_OUTPUTS)
        assert len(q_vr) == n_wells and len(out_vr) == n_out
        self.u, self.R, self.counted = np.empty(n), np.empty(n), np.zeros(n_counted)
        self.node_events = np.zeros(n)
        self._work = np.empty(6 * n + n_counted + n_out + n_wells)
        k = self.struct = kernels.PlantStruct()
        k.n_nodes, k.n_wells, k.m_u, k.n_counted = n, n_wells, model.m_u, n_counted
        k.n_triangles = model._triangles.shape[1]
        k.gamma2, k.u_lower, k.u_upper = p.gamma2, p.u_lower, p.u_upper
        k.M, k.S = keep.csr(model.diffusion.M), keep.csr(model.diffusion.S)
        k.of_u, k.of_R = keep.csr(model._of_u), keep.csr(model._of_R)
        k.gamma1 = keep.address(model.gamma1)
        k.triangle_area = keep.address(model._triangle_area)
        k.triangles = keep.index(model._triangles)
        k.values = values.ctypes.data
        k.q_vr, k.out_vr = keep.index(q_vr), keep.index(out_vr)
        k.u, k.R, k.counted = self.u.ctypes.data, self.R.ctypes.data, self.counted.ctypes.data
        k.work = self._work.ctypes.data
        k.node_events = self.node_events.ctypes.data
        k.h = float("nan")  # no step size prepared: the first step prepares one
        self._keep, self._factors = keep, None
        self.pointer = ctypes.addressof(k)
        self.state = model.state

    @classmethod
    def standalone(cls, model: ReservoirModel, step) -> PlantKernel:
        """A kernel over its own values, [Q, then the outputs] (for the tests and
        benchmarks that run it without an FMU)."""
        n_wells, n_out = model.n_wells, model.limits_index + len(LIMIT_OUTPUTS)
        return cls(model, np.zeros(n_wells + n_out), np.arange(n_wells),
                   np.arange(n_wells, n_wells + n_out), step)

    @property
    def state(self) -> PlantState:
        """The state in the buffers, as the model's (copies)."""
        return PlantState(u=self.u.copy(), R=self.R.copy(), events=float(self.counted[0]),
                          events_region=self.counted[1:].copy(),
                          node_events=self.node_events.copy())

    @state.setter
    def state(self, s: PlantState) -> None:
        self.u[:], self.R[:] = s.u, s.R
        self.counted[0] = s.events
        self.counted[1:] = 0.0 if s.events_region is None else s.events_region
        self.node_events[:] = 0.0 if s.node_events is None else s.node_events

    @property
    def steps(self) -> int:
        """Steps the kernel has committed, from Python or from the FMU's layer."""
        return self.struct.steps

    def prepare(self, h: float) -> None:
        """The factors for steps of length h (the model's sub-steps of it)."""
        model, p, k = self.model, self.model.params, self.struct
        n_sub, dt = model.substeps(h)
        diffusion = model.diffusion
        lu = sparse_lu(diffusion.M + (dt * diffusion.c) * diffusion.K)
        keep = kernels.Arrays()
        k.L, k.L_diag = keep.triangular(lu.L)
        k.U, k.U_diag = keep.triangular(lu.U)
        k.perm_r, k.perm_c = keep.index(lu.perm_r), keep.index(lu.perm_c)
        k.n_substeps, k.dt = n_sub, dt
        k.drive_dt, k.gamma2_dt = p.gamma2 * p.background_rate * dt, p.gamma2 * dt
        k.h = h
        self._factors = keep  # the old factors' arrays go only now, after k points here

    def write_outputs(self) -> None:
        """The outputs of the state in the buffers, into ``values`` (the kernel's step
        with h = 0), as the kernel's steps compute them: after a state is installed."""
        self._step(self.pointer, 0.0)

    def step(self, h: float) -> int:
        """One step of length h (>= NEGLIGIBLE_STEP) with Q from ``values``: a
        :mod:`fmi_facade.kernels` return code; on OK the state and outputs are new."""
        assert h >= NEGLIGIBLE_STEP
        if h != self.struct.h:
            self.prepare(h)
        return self._step(self.pointer, h)

