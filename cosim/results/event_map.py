"""Where the events fall: the plant's nodal event counts of a run, as a density map.

The plant integrates R exactly at each node (:mod:`plant_fmu.model`): node_events_n =
int R_n dt since its seismicity clock started [events]. With the mean weights
w_n = int phi_n dA / A the run's count is N = sum_n w_n node_events_n, so the P1 field

    n(x) = node_events(x) / A   [events/m^2],    int_Omega n dA = N,

is the simulated spatial density of the events. The paper's fitted density d(x) (its
fig:density; gamma_1(x) = gamma_1^M d(x)) is a shape in [floor, 1], not a count: drawn
beside n(x) it is scaled to the same total, N d(x) / int d dA. The repository holds no
event catalogue, only the observed total, so nothing here is observed.

An FMU run reads node_events from the plant's serialised end state (the FMU has no
output for a field; :mod:`cosim.engine.event_blob`). ``event_map.npz`` in a run folder
holds them with the geometry file's bytes and the refinement level, so the folder draws
its map alone; the mesh is
rebuilt only to draw it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files import atomic_write

FILE = "event_map.npz"
#: the plant's serialised state arrays that hold the map
STATE_ARRAY = "node_events"


class EventMapError(ValueError):
    """An event map that cannot be read or does not fit its mesh."""


@dataclass(frozen=True, eq=False)
class EventMap:
    node_events: np.ndarray  # (N,) int R dt at each node [events]
    geometry_raw: bytes  # the geometry file's bytes
    refinement: int
    since_s: float  # when the seismicity clock started [s since the data's epoch]
    until_s: float  # the run's end [s since the epoch]

    @property
    def geometry(self):
        """The geometry the map was run on (:class:`reservoir.geometry.Geometry`)."""
        from reservoir.geometry import parse_geometry  # kept by content: read once
        return parse_geometry(self.geometry_raw)

    @property
    def mesh(self):
        """The discretisation the nodes belong to (:class:`reservoir.fem.Discretization`)."""
        from reservoir.fem import discretization  # kept, and read from a stored one
        disc = discretization(self.geometry, self.refinement)
        if disc.n_nodes != len(self.node_events):
            raise EventMapError(f"the map has {len(self.node_events)} nodes, its mesh "
                                f"(refinement {self.refinement}) {disc.n_nodes}")
        return disc

    @property
    def events(self) -> float:
        """N: the run's events, from the nodes (equal to the plant's count to round-off)."""
        return float(self.mesh.mean_weights @ self.node_events)

    def density_per_km2(self) -> np.ndarray:
        """n(x) at the nodes [events/km^2]."""
        return self.node_events / self.mesh.area * 1e6

    def fitted_per_km2(self) -> np.ndarray:
        """The fitted d(x) scaled to the run's total, N d / int d dA, at the nodes
        [events/km^2]."""
        disc = self.mesh
        return self.events * disc.density / (disc.area * (disc.mean_weights @ disc.density)) \
            * 1e6

    def save(self, folder: Path) -> Path:
        import io
        buffer = io.BytesIO()
        np.savez(buffer, node_events=self.node_events,
                 geometry=np.frombuffer(self.geometry_raw, np.uint8),
                 refinement=np.int64(self.refinement),
                 window_s=np.array([self.since_s, self.until_s]))
        path = Path(folder) / FILE
        atomic_write(path, buffer.getvalue())
        return path

    @classmethod
    def load(cls, folder: Path) -> EventMap:
        path = Path(folder) / FILE
        try:
            with np.load(path, allow_pickle=False) as f:
                node_events, raw = f["node_events"], f["geometry"].tobytes()
                level, window = int(f["refinement"]), f["window_s"]
        except (OSError, ValueError, KeyError) as exc:
            raise EventMapError(f"{path}: not an event map ({exc})") from None
        if node_events.ndim != 1 or window.shape != (2,):
            raise EventMapError(f"{path}: not an event map (arrays of the wrong shape)")
        return cls(node_events.astype(float), raw, level, float(window[0]), float(window[1]))


def geometry_bytes(geometry) -> bytes:
    """The bytes of a scenario's geometry file (a path; None: the installed one)."""
    from reservoir.geometry import DEFAULT_GEOMETRY
    return Path(geometry or DEFAULT_GEOMETRY).read_bytes()
