"""P1 triangle mesh of the reservoir outline, built with numpy/scipy only.

Level 0 is a smoothed hexagonal lattice of spacing ``edge_length`` inside the outline,
joined to nodes on the outline and triangulated by Delaunay (about 446 triangles for the
default Groningen file, as in the paper's appendix B). Level L splits every triangle into
four, L times (scikit-fem's ``refined``), so a level-L triangle ``e`` descends from the
level-0 triangle ``e % n0``.

Regions and well supports are defined on level 0 and inherited by the children, so they
are the same sets at every level. That keeps region averages and source integrals exact
and comparable across a convergence study:
  * output region V_k = union of level-0 triangles whose centroid lies in region k;
  * well support V_i* = the level-0 triangle that contains well i.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .geometry import Geometry, GeometryError, points_in_polygon

SMOOTHING_SWEEPS = 8


def _boundary_nodes(outline: np.ndarray, spacing: float) -> np.ndarray:
    nodes = []
    for a, b in zip(outline, np.roll(outline, -1, axis=0)):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        s = np.arange(n)[:, None] / n
        nodes.append(a + s * (b - a))
    return np.vstack(nodes)


def _distance_to_outline(points: np.ndarray, outline: np.ndarray) -> np.ndarray:
    a, b = outline, np.roll(outline, -1, axis=0)
    ab = b - a
    d = np.full(len(points), np.inf)
    for ai, abi in zip(a, ab):
        s = np.clip(((points - ai) @ abi) / (abi @ abi), 0.0, 1.0)
        d = np.minimum(d, np.linalg.norm(points - (ai + s[:, None] * abi), axis=1))
    return d


def _triangulate(points: np.ndarray, outline: np.ndarray) -> np.ndarray:
    from scipy.spatial import Delaunay  # here: a stored discretisation needs no mesh built
    t = Delaunay(points).simplices
    keep = points_in_polygon(points[t].mean(axis=1), outline)
    t = t[keep]
    # Drop slivers that Delaunay leaves along a concave outline.
    area = _signed_area(points, t)
    return t[np.abs(area) > 1e-9 * np.abs(area).max()]


def _signed_area(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def base_mesh(outline_km: np.ndarray, edge_length_km: float) -> tuple[np.ndarray, np.ndarray]:
    """Level-0 nodes (N x 2, km) and counter-clockwise triangles (T x 3)."""
    s = edge_length_km
    boundary = _boundary_nodes(outline_km, s)
    lo, hi = outline_km.min(axis=0), outline_km.max(axis=0)
    rows = np.arange(lo[1], hi[1] + s, s * np.sqrt(3) / 2)
    lattice = np.vstack([np.column_stack([np.arange(lo[0] + (k % 2) * s / 2, hi[0] + s, s),
                                          np.full(len(np.arange(lo[0] + (k % 2) * s / 2, hi[0] + s, s)), y)])
                         for k, y in enumerate(rows)])
    inside = points_in_polygon(lattice, outline_km)
    inside &= _distance_to_outline(lattice, outline_km) > 0.5 * s
    interior = lattice[inside]
    points = np.vstack([boundary, interior])
    nb = len(boundary)
    for _ in range(SMOOTHING_SWEEPS):
        # Laplacian smoothing of interior nodes; boundary nodes stay on the outline.
        t = _triangulate(points, outline_km)
        edges = np.vstack([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
        edges = np.vstack([edges, edges[:, ::-1]])
        total = np.zeros_like(points)
        np.add.at(total, edges[:, 0], points[edges[:, 1]])
        count = np.bincount(edges[:, 0], minlength=len(points))[:, None]
        moved = np.where(count > 0, total / np.maximum(count, 1), points)
        points[nb:] = moved[nb:]
    t = _triangulate(points, outline_km)
    used = np.unique(t)
    renumber = np.full(len(points), -1)
    renumber[used] = np.arange(len(used))
    points, t = points[used], renumber[t]
    flip = _signed_area(points, t) < 0
    t[flip] = t[flip][:, [0, 2, 1]]
    return points, t


@dataclass(frozen=True)
class ReservoirMesh:
    """Level-L mesh with the region of each triangle and the support of each well.

    Attributes
    ----------
    p : (2, N) node coordinates [m].
    t : (3, T) node indices of each triangle.
    element_region : (T,) int, 0..m_u-1 for the pressure regions, m_u for the
        seismicity region, m_u + 1 for the free remainder (an explicit seismicity region
        only).
    well_support : list of (T,) bool masks, the triangles of V_i*.
    mesh : the skfem.MeshTri of p and t, made on first use (a stored discretisation,
        :func:`reservoir.fem.discretization`, is read without scikit-fem).
    """

    p: np.ndarray
    t: np.ndarray
    level: int
    n_base_elements: int
    element_region: np.ndarray
    well_support: tuple[np.ndarray, ...]

    @cached_property
    def mesh(self):
        from skfem import MeshTri
        return MeshTri(self.p, self.t)

    @property
    def n_elements(self) -> int:
        return self.t.shape[1]


def build_mesh(geometry: Geometry, level: int = 0) -> ReservoirMesh:
    if not isinstance(level, (int, np.integer)) or level < 0:
        raise ValueError(f"refinement level must be a non-negative integer, got {level!r}")
    p0, t0 = base_mesh(geometry.outline_km, geometry.edge_length_km)
    n0 = len(t0)
    centroids = p0[t0].mean(axis=1)
    base_region = geometry.region_of_point(centroids)
    m_u = geometry.n_pressure_regions
    if geometry.explicit_seismicity_region:
        for k, what in ((m_u, f"the seismicity region '{geometry.seismicity_region_name}'"),
                        (m_u + 1, "the free remainder (outside every output region)")):
            if not np.any(base_region == k):
                raise GeometryError(f"{what} contains no mesh triangle; change the "
                                    f"seismicity region or reduce mesh.edge_length")
    for k, region in enumerate(geometry.pressure_regions):
        if not np.any(base_region == k):
            raise GeometryError(f"pressure region '{region.name}' contains no mesh triangle; "
                                f"enlarge it or reduce mesh.edge_length")

    base_support = _containing_triangle(p0, t0, geometry.well_positions_km)
    for i, e in enumerate(base_support):
        if e < 0:
            raise GeometryError(f"well '{geometry.well_names[i]}' lies in no mesh triangle")
    shared = [(geometry.well_names[i], geometry.well_names[j])
              for i in range(len(base_support)) for j in range(i + 1, len(base_support))
              if base_support[i] == base_support[j]]
    if shared:
        raise GeometryError(f"wells {shared[0]} share one support triangle; move them apart "
                            f"or reduce mesh.edge_length")
    for i, e in enumerate(base_support):
        expected = geometry.region_of_point(geometry.well_positions_km[i])[0]
        if base_region[e] != expected:
            raise GeometryError(f"the support triangle of well '{geometry.well_names[i]}' is not "
                                f"inside the region that holds the well; move the well away from "
                                f"the region boundary (paper, Assumption 4: V_i* inside V_k)")

    from skfem import MeshTri
    mesh = MeshTri(p0.T * 1e3, t0.T)  # km -> m
    if level:
        mesh = mesh.refined(level)
    parent = np.arange(mesh.t.shape[1]) % n0
    built = ReservoirMesh(
        p=mesh.p, t=mesh.t, level=int(level), n_base_elements=n0,
        element_region=base_region[parent],
        well_support=tuple(parent == e for e in base_support),
    )
    built.__dict__["mesh"] = mesh  # the cached_property's slot: the mesh just made
    return built


def _containing_triangle(p: np.ndarray, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    found = np.full(len(points), -1)
    for k, x in enumerate(points):
        d = ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
        l1 = ((b[:, 0] - x[0]) * (c[:, 1] - x[1]) - (b[:, 1] - x[1]) * (c[:, 0] - x[0])) / d
        l2 = ((c[:, 0] - x[0]) * (a[:, 1] - x[1]) - (c[:, 1] - x[1]) * (a[:, 0] - x[0])) / d
        hit = np.flatnonzero((l1 >= 0) & (l2 >= 0) & (1 - l1 - l2 >= 0))
        if len(hit):
            found[k] = hit[0]
    return found
