"""Reservoir geometry: outline, well sources, output regions and event density.

One TOML file (default ``data/groningen.toml``) is the single source of truth for the
plant and the controller. Coordinates and lengths are in km. The file is validated on
load; every error names the entry that is wrong.

Checked here (mesh independent):
  * the outline is a simple polygon with positive area;
  * every well lies strictly inside the outline, names are unique;
  * every pressure region lies inside the outline, regions are pairwise disjoint;
  * every pressure region and the seismicity region holds at least one well (paper,
    Assumption 4).

The seismicity region is the complement of the pressure regions (the paper's section
4.1), unless ``[seismicity_region]`` gives it explicitly: a circle or a polygon, or
``density_at_least = d0``, the points where d(x) >= d0 (the high-density core). It
never overlaps a pressure region (the pressure regions are taken out of it). An
explicit region leaves a free remainder: its wells belong to no output region, so their
columns of B0 are zero, and the plant still counts its events apart.
The mesh-level checks (one well per support triangle, non-empty regions) are in
:mod:`reservoir.mesh`.
"""
from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .toml_text import describe

DEFAULT_GEOMETRY = Path(__file__).parent / "data" / "groningen.toml"


def shipped_geometries() -> dict[str, Path]:
    """The geometries this package ships, by name (``groningen``, ``groningen-core``): a
    scenario names one so, and a copy of it anywhere still finds it."""
    return {p.stem: p for p in sorted(DEFAULT_GEOMETRY.parent.glob("*.toml"))}
#: the most nodes a level-0 mesh may have (the default file's has about 250): a tiny
#: edge_length made the mesher run for minutes, or fail with "Maximum allowed size
#: exceeded", naming no entry
MAX_BASE_NODES = 200_000


class GeometryError(ValueError):
    """A geometry file that cannot be used; the message names the file and the entry."""


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule point-in-polygon test, vectorised over ``points`` (N x 2)."""
    x, y = np.asarray(points, float).reshape(-1, 2).T
    inside = np.zeros(x.shape, bool)
    px, py = polygon[:, 0], polygon[:, 1]
    qx, qy = np.roll(px, -1), np.roll(py, -1)
    for ax, ay, bx, by in zip(px, py, qx, qy):
        crosses = (ay > y) != (by > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = ax + (y - ay) * (bx - ax) / (by - ay)
        inside ^= crosses & (x < xint)
    return inside


def polygon_area(polygon: np.ndarray) -> float:
    x, y = polygon.T
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@dataclass(frozen=True, eq=False)  # compared and hashed by identity (holds arrays)
class Region:
    """A circle (``center``, ``radius``) or a ``polygon``, coordinates in km."""

    name: str
    polygon: np.ndarray | None = None
    center: tuple[float, float] | None = None
    radius: float | None = None

    def contains(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, float).reshape(-1, 2)
        if self.polygon is not None:
            return points_in_polygon(points, self.polygon)
        return np.hypot(*(points - np.asarray(self.center)).T) < self.radius


@dataclass(frozen=True)
class Density:
    """d(x) = floor + (1 - floor) exp(-|x - center|^2 / (2 width^2)); max 1, min floor."""

    center: tuple[float, float]
    width_km: float
    floor: float

    def __call__(self, points_km: np.ndarray) -> np.ndarray:
        r2 = np.sum((np.asarray(points_km, float) - np.asarray(self.center)) ** 2, axis=-1)
        # float64, not Python floats: a huge width (a scaled one) is the uniform limit
        # d = 1, not an OverflowError
        with np.errstate(over="ignore"):
            spread = 2.0 * np.square(np.float64(self.width_km))
        return self.floor + (1.0 - self.floor) * np.exp(-r2 / spread)


@dataclass(frozen=True, eq=False)  # compared and hashed by identity (holds arrays)
class Geometry:
    name: str
    outline_km: np.ndarray
    well_names: tuple[str, ...]
    well_positions_km: np.ndarray
    pressure_regions: tuple[Region, ...]
    seismicity_region_name: str
    density: Density
    edge_length_km: float
    digest: str  # sha256 of the file bytes: tells which geometry an FMU was built for
    #: an explicit seismicity region (None: the complement of the pressure regions)
    seismicity_region: Region | None = None
    #: the seismicity region as {d(x) >= this} outside the pressure regions (or None)
    seismicity_density_at_least: float | None = None
    #: the file's bytes (an FMU built for this geometry carries them)
    raw: bytes = b""

    @property
    def explicit_seismicity_region(self) -> bool:
        return self.seismicity_region is not None or \
            self.seismicity_density_at_least is not None

    def region_of_point(self, points: np.ndarray) -> np.ndarray:
        """0..m_u-1 for the pressure regions, m_u for the seismicity region, m_u + 1 for
        the free remainder (only with an explicit seismicity region)."""
        points = np.asarray(points, float).reshape(-1, 2)
        index = self.pressure_region_of_point(points)
        m_u = self.n_pressure_regions
        outside = index < 0
        if not self.explicit_seismicity_region:
            index[outside] = m_u
            return index
        if self.seismicity_region is not None:
            in_sr = self.seismicity_region.contains(points)
        else:
            in_sr = self.density(points) >= self.seismicity_density_at_least
        index[outside] = np.where(in_sr[outside], m_u, m_u + 1)
        return index

    @property
    def n_wells(self) -> int:
        return len(self.well_names)

    @property
    def n_pressure_regions(self) -> int:
        return len(self.pressure_regions)

    @property
    def event_region_names(self) -> tuple[str, ...]:
        """The regions whose events the plant counts apart: the pressure regions, the
        seismicity region, then the free remainder if the seismicity region is explicit."""
        return tuple(r.name for r in self.pressure_regions) + (self.seismicity_region_name,) \
            + (("Free remainder",) if self.explicit_seismicity_region else ())

    def pressure_region_of_point(self, points: np.ndarray) -> np.ndarray:
        """Index of the pressure region holding each point, or -1 (seismicity region)."""
        points = np.asarray(points, float).reshape(-1, 2)
        index = np.full(len(points), -1)
        for k, region in enumerate(self.pressure_regions):
            index[region.contains(points)] = k
        return index


def _require(table: dict, key: str, where: str, source: Path):
    if not isinstance(table, dict):
        raise GeometryError(f"{source}: {where}: expected a table, got {_kind(table)}")
    if key not in table:
        raise GeometryError(f"{source}: {where}: missing key '{key}'")
    return table[key]


def _list(value, where: str, source: Path) -> list:
    if not isinstance(value, list):
        raise GeometryError(f"{source}: {where}: expected an array, got {_kind(value)}")
    return value


def _kind(value) -> str:
    """What a TOML value is, in a message: its type, not its text."""
    return {dict: "a table", list: "an array", str: "a string", bool: "a boolean",
            int: "an integer", float: "a float"}.get(type(value), type(value).__name__)


def _point(value, where: str, source: Path) -> np.ndarray:
    arr = np.asarray(value, float) if _is_number_list(value, 2) else None
    if arr is None or not np.all(np.isfinite(arr)):
        raise GeometryError(f"{source}: {where}: expected [x, y] in km, got {value!r}")
    return arr


def _is_number_list(value, n: int) -> bool:
    return (isinstance(value, list) and len(value) == n
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))


def _number(value, where: str, source: Path) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
        raise GeometryError(f"{source}: {where}: expected a number, got {value!r}")
    return float(value)


def _lattice_nodes(outline: np.ndarray, edge: float) -> float:
    """About how many lattice nodes the level-0 mesh puts in the outline's bounding box
    (:func:`reservoir.mesh.base_mesh`, a hexagonal lattice of spacing ``edge``)."""
    width, height = (float(x) for x in outline.max(axis=0) - outline.min(axis=0))
    return (width / edge + 1) * (height / (edge * 3 ** 0.5 / 2) + 1)  # inf, never a warning


def _positive(value, where: str, source: Path) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0 \
            or not np.isfinite(value):
        raise GeometryError(f"{source}: {where}: expected a positive number, got {value!r}")
    return float(value)


def _region(entry: dict, where: str, source: Path) -> Region:
    name = str(_require(entry, "name", where, source))
    where = f"{where} '{name}'"
    if "polygon" in entry:
        poly = np.array([_point(p, f"{where}: polygon", source) for p in entry["polygon"]])
        if len(poly) < 3 or abs(polygon_area(poly)) <= 0:
            raise GeometryError(f"{source}: {where}: polygon needs 3 or more vertices and an area")
        return Region(name, polygon=poly)
    center = _point(_require(entry, "center", where, source), f"{where}: center", source)
    radius = _positive(_require(entry, "radius", where, source), f"{where}: radius", source)
    return Region(name, center=tuple(center), radius=radius)


def load_geometry(path: str | Path = DEFAULT_GEOMETRY) -> Geometry:
    """Read and validate a geometry TOML file (see ``data/groningen.toml``)."""
    source = Path(path)
    try:
        raw = source.read_bytes()
    except OSError as exc:
        raise GeometryError(f"{source}: cannot read geometry file ({exc.strerror})") from None
    return parse_geometry(raw, source)


#: geometries already read, by (sha256 of the bytes, source): a run reads the same file in
#: the master, the plant and the controller, and its checks cost ~25 ms a read. A
#: Geometry is frozen, so sharing one is safe; an edited file has another digest.
_PARSED: dict[tuple[str, str], Geometry] = {}
_PARSED_MAX = 8


def parse_geometry(raw: bytes, source: Path = Path("<geometry>")) -> Geometry:
    """A geometry from a file's bytes (``source`` names it in errors)."""
    key = (hashlib.sha256(raw).hexdigest(), str(source))
    if key not in _PARSED:
        if len(_PARSED) >= _PARSED_MAX:
            del _PARSED[next(iter(_PARSED))]
        _PARSED[key] = _parse_geometry(raw, source)
    return _PARSED[key]


def _parse_geometry(raw: bytes, source: Path) -> Geometry:
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:  # its text would quote the file's bytes
        raise GeometryError(f"{source}: not valid TOML (not UTF-8 text at byte "
                            f"{exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise GeometryError(f"{source}: not valid TOML ({describe(exc)})") from None

    outline = np.array([_point(p, f"outline vertex {i + 1}", source) for i, p in enumerate(
        _list(_require(data, "outline", "top level", source), "outline", source))])
    if len(outline) < 3:
        raise GeometryError(f"{source}: outline: needs at least 3 vertices")
    if polygon_area(outline) < 0:
        outline = outline[::-1].copy()
    if polygon_area(outline) <= 0:
        raise GeometryError(f"{source}: outline: polygon has no area")
    _check_simple(outline, source)

    wells = _require(data, "wells", "top level", source)
    if not isinstance(wells, list) or not wells:
        raise GeometryError(f"{source}: wells: expected a non-empty list of [[wells]] tables")
    names = tuple(str(_require(w, "name", f"well {i + 1}", source)) for i, w in enumerate(wells))
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise GeometryError(f"{source}: wells: duplicate names {duplicates}")
    positions = np.array([_point(_require(w, "position", f"well '{n}'", source),
                                 f"well '{n}': position", source) for w, n in zip(wells, names)])
    outside = ~points_in_polygon(positions, outline)
    if outside.any():
        bad = [names[i] for i in np.flatnonzero(outside)]
        raise GeometryError(f"{source}: wells {bad} lie outside the outline")

    regions = tuple(_region(r, f"pressure region {i + 1}", source) for i, r in enumerate(
        _list(_require(data, "pressure_regions", "top level", source), "pressure_regions",
              source)))
    if not regions:
        raise GeometryError(f"{source}: pressure_regions: need at least one region")

    sr = data.get("seismicity_region", {})
    if not isinstance(sr, dict):
        raise GeometryError(f"{source}: seismicity_region: expected a table, got {_kind(sr)}")
    sr_name = str(sr.get("name", "Complement"))
    sr_region = sr_density = None
    if "polygon" in sr or "center" in sr:
        sr_region = _region(sr, "seismicity_region", source)
    elif "density_at_least" in sr:
        sr_density = _positive(sr["density_at_least"], "seismicity_region: density_at_least",
                               source)
    dens = _require(data, "density", "top level", source)
    density = Density(
        center=tuple(_point(_require(dens, "center", "density", source), "density: center", source)),
        width_km=_positive(_require(dens, "width", "density", source), "density: width", source),
        floor=_number(_require(dens, "floor", "density", source), "density: floor", source),
    )
    if not 0.0 < density.floor <= 1.0:
        raise GeometryError(f"{source}: density: floor must be in (0, 1] so that gamma_1 > 0 "
                            f"(paper, Assumption 3), got {density.floor!r}")
    edge = _positive(_require(data.get("mesh", {}), "edge_length", "mesh", source),
                     "mesh: edge_length", source)
    nodes = _lattice_nodes(outline, edge)
    if nodes > MAX_BASE_NODES:
        raise GeometryError(f"{source}: mesh: edge_length: {edge:g} km puts about {nodes:.3g} "
                            f"nodes in the level-0 mesh of this outline; at most "
                            f"{MAX_BASE_NODES} (a finer mesh: the plant's refinement)")
    geometry = Geometry(
        name=str(data.get("name", source.stem)), outline_km=outline, well_names=names,
        well_positions_km=positions, pressure_regions=regions, seismicity_region_name=sr_name,
        density=density, edge_length_km=edge, digest=hashlib.sha256(raw).hexdigest(),
        seismicity_region=sr_region, seismicity_density_at_least=sr_density, raw=bytes(raw),
    )
    _check_regions(outline, regions, positions, names, source, geometry)
    return geometry


def _check_simple(outline: np.ndarray, source: Path) -> None:
    n = len(outline)
    a, b = outline, np.roll(outline, -1, axis=0)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_cross(a[i], b[i], a[j], b[j]):
                raise GeometryError(f"{source}: outline: edges {i + 1} and {j + 1} cross")


def _segments_cross(p1, p2, q1, q2) -> bool:
    def orient(a, b, c):
        return np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    return (orient(p1, p2, q1) * orient(p1, p2, q2) < 0
            and orient(q1, q2, p1) * orient(q1, q2, p2) < 0)


def _grid_points_in(region: Region, xs: np.ndarray, ys: np.ndarray):
    """The grid (xs x ys, row-major by y) points inside ``region``: their flat indices
    into the whole grid, and the points."""
    if region.polygon is not None:
        low, high = region.polygon.min(axis=0), region.polygon.max(axis=0)
    else:
        low = np.asarray(region.center) - region.radius
        high = np.asarray(region.center) + region.radius
    i0, i1 = np.searchsorted(xs, low[0]), np.searchsorted(xs, high[0], side="right")
    j0, j1 = np.searchsorted(ys, low[1]), np.searchsorted(ys, high[1], side="right")
    ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1))
    points = np.column_stack([xs[ii.ravel()], ys[jj.ravel()]])
    held = region.contains(points)
    return (jj.ravel() * len(xs) + ii.ravel())[held], points[held]


def _check_regions(outline, regions, positions, names, source, geometry) -> None:
    # A 0.1 km sampling grid is fine enough for regions of a few km and keeps the check
    # independent of the mesh. Each region is tested on the grid's points in its bounding
    # box only: no point outside it lies in the region, so the verdicts are those of the
    # whole grid, in a tenth of the time (the whole grid took 17 ms of each of a run's
    # three readings of the default file, one per FMU and the master's).
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    xs, ys = np.arange(lo[0], hi[0], 0.1), np.arange(lo[1], hi[1], 0.1)
    inside = [_grid_points_in(r, xs, ys) for r in regions]  # (indices, points) of each
    for r, (index, points) in zip(regions, inside):
        if not index.size:
            raise GeometryError(f"{source}: pressure region '{r.name}' is empty")
        # 2 %: grid cells cut by the outline
        if (~points_in_polygon(points, outline)).sum() > 0.02 * index.size:
            raise GeometryError(f"{source}: pressure region '{r.name}' extends outside the outline")
    for i in range(len(regions)):
        for j in range(i + 1, len(regions)):
            if np.intersect1d(inside[i][0], inside[j][0], assume_unique=True).size:
                raise GeometryError(f"{source}: pressure regions '{regions[i].name}' and "
                                    f"'{regions[j].name}' overlap; regions must be disjoint "
                                    f"(paper, Assumption 4)")
    in_any = np.zeros(len(positions), bool)
    for r in regions:
        held = r.contains(positions)
        if not held.any():
            raise GeometryError(f"{source}: pressure region '{r.name}' holds no well; every "
                                f"output region needs one (paper, Assumption 4)")
        in_any |= held
    if not geometry.explicit_seismicity_region and in_any.all():
        raise GeometryError(f"{source}: the seismicity region (complement of the pressure "
                            f"regions) holds no well (paper, Assumption 4)")
    if geometry.explicit_seismicity_region:
        m_u = len(regions)
        gx, gy = np.meshgrid(xs, ys)
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        if not (geometry.region_of_point(grid[points_in_polygon(grid, outline)]) == m_u).any():
            raise GeometryError(f"{source}: the seismicity region '{geometry.seismicity_region_name}'"
                                f" is empty")
        if not (geometry.region_of_point(positions) == m_u).any():
            raise GeometryError(f"{source}: the seismicity region '{geometry.seismicity_region_name}'"
                                f" holds no well (paper, Assumption 4)")
