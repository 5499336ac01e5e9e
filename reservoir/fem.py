"""P1 finite-element matrices of the depth-averaged plant (paper appendix B).

Weak form of eq:diff2D with no-flux boundaries, u in Pa, x in m, t in s:

    M du/dt + c_hy K u = F Q / (beta h),

  M_jk = int phi_j phi_k dA           (mass)
  K_jk = int grad phi_j . grad phi_k dA  (stiffness; K 1 = 0, so no flux leaves)
  F_ji = int B_i phi_j dA             (well i; B_i = 1/|V_i*| on its support, eq:B)

Since sum_j F_ji = int B_i dA = 1 to round-off, 1^T M du/dt = sum_i Q_i / (beta h): the
discrete mass balance is exact. Region outputs (eq:output) are exact area averages of the
P1 fields: y_k = w_k . u with (w_k)_j = int_{V_k} phi_j dA / |V_k|.

:func:`discretization` keeps each result, in memory and in files: an FMU's build stores
its geometry's level 0 in the FMU (``data/computed/`` beside this module), and the master
keeps one per geometry and level in its cache folder (:func:`use_store`). A stored one is
the computed one to the bit (its arrays, saved as they are), and reading it needs neither
scikit-fem nor scipy.spatial: their imports and three discretisations (the master, the
plant FMU and the controller FMU each have their own copy of this module) were 0.23 s of
a 1.5 s run.
"""
from __future__ import annotations

import hashlib
import os
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import scipy.sparse as sp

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
    from skfem import Basis, ElementTriP1
    from skfem.models.poisson import unit_load
    return unit_load.assemble(Basis(mesh, ElementTriP1(), elements=np.flatnonzero(elements)))


def discretize(geometry: Geometry, level: int = 0) -> Discretization:
    from skfem import Basis, ElementTriP1
    from skfem.models.poisson import laplace, mass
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
    object per file content) and level, shared by the plant, the regions and the master;
    read from a stored file where there is one (see the module's docstring)."""
    cached = _store / _cached_name(geometry, level) if _store else None
    for path in (BUILT / built_name(geometry, level), *([cached] if cached else [])):
        stored = read_discretization(path, geometry)
        if stored is not None:
            return stored
    computed = discretize(geometry, level)
    if cached:
        try:
            write_discretization(cached, computed, geometry)
        except OSError:  # a store that cannot be kept is slower, not wrong
            pass
    return computed


#: where an FMU's build puts the discretisation it computed (a folder of this package)
BUILT = Path(__file__).parent / "data" / "computed"
_store: Path | None = None
_FORMAT = 1  # of the stored files; a change of the arrays kept changes it
_CSR = ("data", "indices", "indptr", "shape")


def use_store(folder: str | Path | None) -> None:
    """Keep discretisations in ``folder`` too (the master's cache; None: in memory only)."""
    global _store
    _store = None if folder is None else Path(folder)


def built_name(geometry: Geometry, level: int) -> str:
    """The file an FMU's build stores (it is built with the code that reads it)."""
    return f"discretization-{geometry.digest[:16]}-L{int(level)}.npz"


def _cached_name(geometry: Geometry, level: int) -> str:
    """A cache file's name: the geometry, the level and the code and libraries that
    compute it, so that an edit of the mesh or the assembly is never served stale."""
    import importlib.metadata
    digest = hashlib.sha256()
    for name in ("geometry.py", "mesh.py", "fem.py"):
        digest.update((Path(__file__).parent / name).read_bytes())
    for package in ("numpy", "scipy", "scikit-fem"):
        digest.update(importlib.metadata.version(package).encode())
    digest.update(f"{_FORMAT} {sys.version_info[:2]}".encode())
    return f"discretization-{geometry.digest[:16]}-L{int(level)}-{digest.hexdigest()[:16]}.npz"


def _npz(d: Discretization, geometry: Geometry) -> bytes:
    """The stored file: every array of ``d`` as it is, with what it was computed for."""
    import io
    out = {"format": np.array(_FORMAT), "geometry": np.array(geometry.digest),
           "level": np.array(d.mesh.level), "n_base_elements": np.array(d.mesh.n_base_elements),
           "p": d.mesh.p, "t": d.mesh.t, "element_region": d.mesh.element_region,
           "well_support": np.array(d.mesh.well_support), "F": d.F,
           "region_weights": d.region_weights, "region_area": d.region_area,
           "mean_weights": d.mean_weights, "area": np.array(d.area), "density": d.density,
           "well_region": d.well_region}
    for name, matrix in (("M", d.M), ("K", d.K)):
        out.update({f"{name}_{part}": np.asarray(getattr(matrix, part)) for part in _CSR})
    buffer = io.BytesIO()
    np.savez(buffer, **out)
    return buffer.getvalue()


def write_discretization(path: Path, d: Discretization, geometry: Geometry) -> None:
    """``d`` as a file that :func:`read_discretization` gives back to the bit."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f"{path.name}.{os.getpid()}.partial")
    partial.write_bytes(_npz(d, geometry))
    os.replace(partial, path)  # whole or absent, for a reader in another process


def built_discretization(geometry: Geometry) -> dict[str, bytes]:
    """What an FMU's build ships for :func:`discretization` to read: ``geometry``'s level
    0 (the plant's default refinement; the controller's regions), {path in the package:
    bytes}."""
    return {f"reservoir/{BUILT.relative_to(Path(__file__).parent).as_posix()}/"
            f"{built_name(geometry, 0)}": _npz(discretization(geometry, 0), geometry)}


def read_discretization(path: Path, geometry: Geometry) -> Discretization | None:
    """The stored discretisation of ``geometry`` at ``path``, or None where there is none
    or it is not whole (it is then computed again)."""
    import zipfile
    try:
        with np.load(path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):  # absent, cut, not an npz
        return None
    try:
        if int(a["format"]) != _FORMAT or str(a["geometry"]) != geometry.digest:
            return None
        M, K = (sp.csr_matrix(tuple(a[f"{m}_{part}"] for part in _CSR[:3]),
                              shape=tuple(a[f"{m}_shape"])) for m in ("M", "K"))
        mesh = ReservoirMesh(p=a["p"], t=a["t"], level=int(a["level"]),
                             n_base_elements=int(a["n_base_elements"]),
                             element_region=a["element_region"],
                             well_support=tuple(a["well_support"]))
        return Discretization(mesh=mesh, M=M, K=K, F=a["F"],
                              region_weights=a["region_weights"],
                              region_area=a["region_area"], mean_weights=a["mean_weights"],
                              area=float(a["area"]), density=a["density"],
                              well_region=a["well_region"])
    except (KeyError, ValueError, TypeError):
        return None
