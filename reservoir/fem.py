"""P1 finite-element matrices of the depth-averaged plant (paper appendix B).

Weak form of eq:diff2D with no-flux boundaries, u in Pa, x in m, t in s:

    M du/dt + c_hy K u = F Q / (beta h),

  M_jk = int phi_j phi_k dA           (mass)
  K_jk = int grad phi_j . grad phi_k dA  (stiffness; K 1 = 0, so no flux leaves)
  F_ji = int B_i phi_j dA             (well i; B_i = 1/|V_i*| on its support, eq:B)

Since sum_j F_ji = int B_i dA = 1 to round-off, 1^T M du/dt = sum_i Q_i / (beta h): the
discrete mass balance is exact. Region outputs (eq:output) are exact area averages of the
P1 fields: y_k = w_k . u with (w_k)_j = int_{V_k} phi_j dA / |V_k|.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from skfem import Basis, ElementTriP1
from skfem.models.poisson import laplace, mass, unit_load

from .geometry import Geometry
from .mesh import ReservoirMesh, build_mesh


@dataclass(frozen=True)
class Discretization:
    """Matrices and weights for one mesh. Region index m_u is the seismicity region, m_u + 1
    the free remainder (if the geometry has one)."""

    mesh: ReservoirMesh
    M: sp.csr_matrix
    K: sp.csr_matrix
    F: np.ndarray  # (N, n_wells), columns sum to 1
    region_weights: np.ndarray  # (m_u + 1, N), rows sum to 1
    region_area: np.ndarray  # (m_u + 1,) m^2
    mean_weights: np.ndarray  # (N,), reservoir average
    area: float  # m^2
    density: np.ndarray  # (N,), d(x) at the nodes, in [floor, 1]
    well_region: np.ndarray  # (n_wells,), region index of each well's support

    @property
    def n_nodes(self) -> int:
        return self.M.shape[0]


def _load_on(mesh, elements: np.ndarray) -> np.ndarray:
    return unit_load.assemble(Basis(mesh, ElementTriP1(), elements=np.flatnonzero(elements)))


def discretize(geometry: Geometry, level: int = 0) -> Discretization:
    rmesh = build_mesh(geometry, level)
    mesh = rmesh.mesh
    basis = Basis(mesh, ElementTriP1())
    M = mass.assemble(basis).tocsr()
    K = laplace.assemble(basis).tocsr()
    ones = np.ones(mesh.t.shape[1], bool)
    total = _load_on(mesh, ones)

    F = np.column_stack([_load_on(mesh, s) for s in rmesh.well_support])
    F /= F.sum(axis=0)  # |V_i*| = sum of int phi_j over the support: int B_i dA = 1

    n_regions = len(geometry.event_region_names)  # + the free remainder, if any
    loads = np.array([_load_on(mesh, rmesh.element_region == k) for k in range(n_regions)])
    region_area = loads.sum(axis=1)
    well_region = np.array([rmesh.element_region[s][0] for s in rmesh.well_support])
    return Discretization(
        mesh=rmesh, M=M, K=K, F=F,
        region_weights=loads / region_area[:, None], region_area=region_area,
        mean_weights=total / total.sum(), area=float(total.sum()),
        density=geometry.density(mesh.p.T / 1e3), well_region=well_region,
    )


@lru_cache(maxsize=8)
def discretization(geometry: Geometry, level: int = 0) -> Discretization:
    """:func:`discretize`, once per geometry (by identity: :func:`load_geometry` gives one
    object per file content) and level, shared by the plant, the regions and the master."""
    return discretize(geometry, level)
