"""The C kernels' side in Python: ctypes mirrors of the structs in
``fmi_facade/native/kernels.h`` (change both together) and the few helpers that point
them at numpy arrays.

Python sets up, C steps. A kernel struct holds only pointers into arrays that its owner
(:class:`plant_fmu.kernel.PlantKernel`, :class:`controller_fmu.kernel.ControllerKernel`)
keeps alive for as long as the struct is used, and the state arrays are written in
place, never replaced: the FMU's C layer may step them in fmi2DoStep without Python.
"""
from __future__ import annotations

import ctypes

import numpy as np
import scipy.sparse as sp

OK, BAD_INPUT, NOT_FINITE, OTHER_STEP = range(4)
NONE, PLANT, CONTROLLER = range(3)

_p = ctypes.c_void_p
_i, _d = ctypes.c_int64, ctypes.c_double


class Csr(ctypes.Structure):
    _fields_ = [("n_rows", _i), ("ptr", _p), ("ind", _p), ("val", _p)]


class PlantStruct(ctypes.Structure):
    _fields_ = [(n, _i) for n in ("n_nodes", "n_wells", "m_u", "n_counted", "n_substeps",
                                  "n_triangles", "steps")] \
        + [(n, _d) for n in ("h", "dt", "drive_dt", "gamma2_dt", "gamma2", "u_lower",
                             "u_upper")] \
        + [(n, Csr) for n in ("M", "S", "L", "U", "of_u", "of_R")] \
        + [(n, _p) for n in ("L_diag", "U_diag", "gamma1", "triangle_area", "perm_r",
                             "perm_c", "triangles", "values", "q_vr", "out_vr", "u", "R",
                             "counted", "work", "node_events")]


class ControllerStruct(ctypes.Structure):
    _fields_ = [(n, _i) for n in ("m", "n", "n_r", "n_inputs", "rate_limit", "steps")] \
        + [(n, _d) for n in ("a1", "a2", "sigma_R_scale", "Q_max")] \
        + [(n, _p) for n in ("P", "W", "W_pinv", "minus_K1", "minus_K2", "rows_ptr",
                             "rows_well", "rows_w", "rows_reach", "values", "input_vr",
                             "y_vr", "r_vr", "D_vr", "ff_vr", "Q_vr", "sigma_vr", "nu_vr",
                             "residual_vr", "limit_vr", "nu", "sigma", "demand",
                             "feedforward", "flags", "work")]


STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double)


class Arrays:
    """The arrays a struct points into, kept alive with it."""

    def __init__(self):
        self._kept: list[np.ndarray] = []

    def address(self, a, dtype=np.float64) -> int:
        a = np.ascontiguousarray(a, dtype=dtype)
        self._kept.append(a)
        return a.ctypes.data

    def index(self, a) -> int:
        return self.address(np.asarray(a, dtype=np.int64).reshape(-1), np.int64)

    def csr(self, A) -> Csr:
        A = sp.csr_matrix(A)
        A.sort_indices()
        return Csr(A.shape[0], self.index(A.indptr), self.index(A.indices),
                   self.address(A.data))

    def triangular(self, A) -> tuple[Csr, int]:
        """(the strict triangle as CSR, the diagonal's address) of a triangular factor."""
        A = sp.csr_matrix(A)
        return self.csr(A - sp.diags(A.diagonal())), self.address(A.diagonal())


def step_function(address: int | None):
    """A kernel's step as a ctypes function, from its address (the FMU's layer offers
    them in :class:`fmi_facade.outcome.Outcome`), or None."""
    return STEP(address) if address else None
