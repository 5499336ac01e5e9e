"""Backward-Euler stepping of the semi-discrete diffusion M u' + c K u = s.

Each step solves (M + dt c K) u_new = M u + dt s. The factorisation of M + dt c K is
cached per step size, so equal sub-steps (and equal communication steps) reuse it.
Backward Euler is L-stable, keeps the discrete mass balance exact,
1^T M (u_new - u) = dt 1^T s, and makes (u_new - u)/dt the exact rate that drives the
seismicity update over the step.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

CACHE_SIZE = 4  # distinct step sizes kept factorised (a run uses one or two)


class ImplicitDiffusion:
    def __init__(self, M: sp.spmatrix, K: sp.spmatrix, diffusivity: float):
        self.M = sp.csc_matrix(M)
        self.K = sp.csc_matrix(K)
        self.c = float(diffusivity)
        self._factors: OrderedDict[float, object] = OrderedDict()

    def _factor(self, dt: float):
        lu = self._factors.get(dt)
        if lu is None:
            lu = splu(sp.csc_matrix(self.M + (dt * self.c) * self.K))
            self._factors[dt] = lu
            if len(self._factors) > CACHE_SIZE:
                self._factors.popitem(last=False)
        else:
            self._factors.move_to_end(dt)
        return lu

    def step(self, u: np.ndarray, source: np.ndarray, dt: float) -> np.ndarray:
        """u at t + dt, with the source s [Pa m^2/s per node] held over the step."""
        return self._factor(dt).solve(self.M @ u + dt * source)
