"""Backward-Euler stepping of the semi-discrete diffusion M u' + c K u = S Q.

Each step solves (M + dt c K) u_new = M u + dt S Q, with S = F / (beta h) the sources
per unit well flux. Backward Euler is L-stable, keeps the discrete mass balance exact,
1^T M (u_new - u) = dt 1^T S Q, and makes (u_new - u)/dt the exact rate that drives the
seismicity update over the step.

How the solve is done depends on the mesh size (:data:`DENSE_MAX_NODES`):

  * small meshes (level 0): the step as a dense affine map,
    u_new = P u + dt G Q with P = A^-1 M and G = A^-1 S, A = M + dt c K. One matrix-vector
    product replaces a sparse triangular solve and the sparse M u (measured in
    ``benchmarks/plant_step_cost.py``), and (dt G) Q is formed once per communication step;
  * larger meshes: a sparse LU of A (SuperLU), with M, S as CSR matrices, so no dense
    N x n_wells product and no threaded BLAS call scales with the mesh.

Either way the factors are cached per step size, so equal sub-steps (and equal
communication steps) reuse them.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

CACHE_SIZE = 4  # distinct step sizes kept factorised (a run uses one or two)
#: above this many nodes the sparse LU is cheaper than the dense map: measured here, 25
#: against 43 us a step at level 0 (252 nodes), 396 against 86 us at level 1 (948)
DENSE_MAX_NODES = 500


class _Dense:
    def __init__(self, A: sp.spmatrix, M: sp.spmatrix, S: np.ndarray, dt: float):
        n = M.shape[0]
        # one dense LAPACK solve for [A^-1 M, A^-1 S]: a few ms at these sizes, where
        # SuperLU with many right-hand sides took 0.1 s
        PG = np.linalg.solve(A.toarray(), np.hstack([M.toarray(), np.asarray(S)]))
        self.P, self.G_dt = np.ascontiguousarray(PG[:, :n]), np.ascontiguousarray(dt * PG[:, n:])

    def forcing(self, Q: np.ndarray, dt: float) -> np.ndarray:
        return self.G_dt @ Q

    def step(self, u: np.ndarray, forcing: np.ndarray) -> np.ndarray:
        u_new = self.P @ u
        u_new += forcing
        return u_new


def sparse_lu(A: sp.spmatrix):
    """SuperLU's factors of the step matrix A = M + dt c K (Pr A Pc = L U). A is
    symmetric positive definite: a symmetric ordering and no pivoting give less fill
    than SuperLU's default (at level 4, 6.1e6 against 7.7e6 entries in L + U, and a
    solve 0.7 times as long, measured here)."""
    return splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                options=dict(SymmetricMode=True))


class _Sparse:
    def __init__(self, A: sp.spmatrix, M: sp.spmatrix, S: sp.csr_matrix, dt: float):
        self.lu = sparse_lu(A)
        self.M, self.S = M, S

    def forcing(self, Q: np.ndarray, dt: float) -> np.ndarray:
        return dt * (self.S @ Q)

    def step(self, u: np.ndarray, forcing: np.ndarray) -> np.ndarray:
        return self.lu.solve(self.M @ u + forcing)


class ImplicitDiffusion:
    def __init__(self, M: sp.spmatrix, K: sp.spmatrix, diffusivity: float, S: np.ndarray):
        self.M = sp.csr_matrix(M)
        self.K = sp.csr_matrix(K)
        self.c = float(diffusivity)
        self.dense = self.M.shape[0] <= DENSE_MAX_NODES
        self.S = np.asarray(S, float) if self.dense else sp.csr_matrix(S)
        self._factors: OrderedDict[float, _Dense | _Sparse] = OrderedDict()

    def stepper(self, dt: float) -> _Dense | _Sparse:
        """The solver of one step of length dt: ``forcing(Q, dt)`` once per flux, then
        ``step(u, forcing)`` per sub-step."""
        f = self._factors.get(dt)
        if f is None:
            A = self.M + (dt * self.c) * self.K
            f = (_Dense if self.dense else _Sparse)(A, self.M, self.S, dt)
            self._factors[dt] = f
            if len(self._factors) > CACHE_SIZE:
                self._factors.popitem(last=False)
        else:
            self._factors.move_to_end(dt)
        return f

    def step(self, u: np.ndarray, Q: np.ndarray, dt: float) -> np.ndarray:
        """u at t + dt with the well fluxes Q held over the step."""
        f = self.stepper(dt)
        return f.step(u, f.forcing(Q, dt))
