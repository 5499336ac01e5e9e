"""A cache of spin-ups and baselines, which the caller passes in.

The spin-up (1963 to the scenario's start) and the uncontrolled baseline are the same
for every run with the same plant, production history, grid and FMU, yet cost about as
much as the closed loop. :class:`SpinUpCache` keeps them in a folder, one file per key.
The key is the sha256 of everything they depend on: the engine and the plant FMU's
identity (:func:`cosim.engine.fmus.fmu_identity`, the one a checkpointed run records; the
in-process model's sources otherwise), the numpy and scipy versions, every plant
parameter, the geometry digest, the production data, the spin-up flag and step, t0 and H;
not n: an entry serves every run up to its baseline's length.
A hit returns bitwise what a fresh spin-up would (a test asserts it): the state is the
FMU's own serialised bytes, the numbers are float64 or their exact JSON repr.

``cosim.simulate(..., cache=SpinUpCache(folder))``; the command line uses a folder in
the user's cache directory (``--no-cache`` turns it off). A cache also keeps the mesh's
matrices of each geometry in ``../discretization`` (:func:`reservoir.fem.use_store`).
Files are written atomically (``.partial`` then rename); an unreadable entry is a miss,
never an error, and a folder that cannot be written keeps nothing, never fails the run:
:attr:`SpinUpCache.failure` says why, for the caller to report (the command line prints
one warning line).
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict
from pathlib import Path

import numpy as np

from fmi_facade import state_blob
from reservoir import fem
from plant_fmu.model import PlantState

from ..files import atomic_write
from .spinup import BASELINE_COLUMNS, BASELINE_UNITS, SpinUp
from ..results.table import Table

_KIND, _VERSION = "cosim-spin-up", "v1"


def spin_up_key(setup, engine: str, plant_fmu: Path | None) -> str:
    import scipy

    from reservoir.regions import output_regions

    from .fmus import fmu_identity, packages, sources_digest
    s, p = setup.scenario, setup.production
    if plant_fmu is not None:
        source = fmu_identity(plant_fmu, "ReservoirPlant", s.geometry)
    else:
        source = sources_digest(packages()["ReservoirPlant"], extra="inprocess")
    # the FMU's identity leaves out the interpreter; these decide a spin-up's last bits
    versions = [np.__version__, scipy.__version__]
    key = {"engine": engine, "source": source, "versions": versions,
           "plant": asdict(setup.plant_params),
           "geometry": setup.regions.digest if setup.regions else output_regions().digest,
           "production": hashlib.sha256(np.asarray(p.years).tobytes()
                                        + np.asarray(p.bcm_per_year).tobytes()).hexdigest(),
           "spin_up": s.spin_up, "spin_up_step": s.spin_up_step, "t0": setup.t0,
           "seismicity_start": s.seismicity_start, "step": setup.step}
    # not the number of steps: a run's baseline is the first rows of a longer one's (the
    # same steps from the same state), so --stop does not spin up again (SpinUpCache.get)
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


class SpinUpCache:
    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.hits = self.misses = 0
        # the mesh's matrices too, beside it: the master's regions then need no scikit-fem
        # (the FMUs carry their own, reservoir.fem.built_discretization)
        fem.use_store(discretization_dir(self.folder))
        #: why the last write failed ("folder: reason"); None while every write worked
        self.failure: str | None = None

    def _write(self, path: Path, data: bytes | str) -> None:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            atomic_write(path, data, shared=True)  # runs side by side share the cache
        except OSError as exc:  # a cache that cannot be kept is slower, not wrong
            self.failure = f"{self.folder}: {exc.strerror or exc}"

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.spinup"

    def get(self, key: str, n_steps: int | None = None) -> SpinUp | None:
        """The entry, its baseline cut to ``n_steps`` (a miss if it is shorter)."""
        try:
            items = state_blob.decode(self._path(key).read_bytes(), _KIND, _VERSION)
            meta = json.loads(items["meta"].tobytes())
            if n_steps is not None and len(items["baseline"]) < n_steps + 1:
                raise ValueError("a shorter run's baseline")
        except (OSError, ValueError, KeyError):
            self.misses += 1
            return None
        state = None
        if meta["state"] == "bytes":
            state = items["state"].tobytes()
        elif meta["state"] == "model":
            state = PlantState(items["u"].copy(), items["R"].copy(), meta["events"],
                               *(items[k].copy() if k in items else None
                                 for k in ("events_region", "node_events")))
        rows = items["baseline"] if n_steps is None else items["baseline"][:n_steps + 1]
        baseline = Table(BASELINE_COLUMNS, BASELINE_UNITS, rows.copy())
        self.hits += 1
        return SpinUp(meta["outputs_t0"], state, baseline, 0.0)

    def put(self, key: str, spin: SpinUp) -> None:
        meta = {"outputs_t0": spin.outputs_t0, "state": "none"}
        items = {"baseline": spin.baseline.rows}
        if isinstance(spin.state, bytes):
            meta["state"] = "bytes"
            items["state"] = np.frombuffer(spin.state, np.uint8)
        elif isinstance(spin.state, PlantState):
            meta.update(state="model", events=spin.state.events)
            items.update(u=spin.state.u, R=spin.state.R)
            items.update({k: v for k in ("events_region", "node_events")
                          if (v := getattr(spin.state, k)) is not None})
        items["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
        self._write(self._path(key), state_blob.encode(_KIND, _VERSION, items))

    # ----- the W searches (controller_fmu.weights), half a second each ---------------------
    def load_weights(self) -> None:
        """Give this process the W searches kept here (none if the file is unreadable)."""
        from controller_fmu import weights
        try:
            known = json.loads((self.folder / WEIGHTS_FILE).read_text())
        except (OSError, ValueError):
            return
        if isinstance(known, dict):
            weights.remember(known)

    def save_weights(self) -> None:
        """Keep this process's W searches here, beside those already kept."""
        from controller_fmu import weights
        found = weights.searches()
        try:
            kept = json.loads((self.folder / WEIGHTS_FILE).read_text())
        except (OSError, ValueError):
            kept = {}
        if not isinstance(kept, dict) or set(found) <= set(kept):
            return
        kept.update(found)
        self._write(self.folder / WEIGHTS_FILE, json.dumps(kept))


#: the W searches, by controller_fmu.weights.search_key
WEIGHTS_FILE = "weights.json"


def discretization_dir(folder: Path) -> Path:
    """Where a cache in ``folder`` keeps the mesh's matrices (beside it)."""
    return Path(folder).parent / "discretization"


def default_cache_dir() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "induced-seismicity-cosim" / "spin-up"
