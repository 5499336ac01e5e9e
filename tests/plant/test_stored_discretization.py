"""A stored discretisation (reservoir.fem.discretization's files: an FMU's built one, the
master's cache) is the computed one to the bit, a damaged file is computed again, and a
warm run reads them without importing scikit-fem or scipy.spatial."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from plant_fmu.model import ReservoirModel
from reservoir import fem
from reservoir.geometry import DEFAULT_GEOMETRY, load_geometry, parse_geometry
from reservoir.parameters import PlantParameters

ARRAYS = ("F", "region_weights", "region_area", "mean_weights", "density", "well_region")


def assert_same(a: fem.Discretization, b: fem.Discretization) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    for name in ("M", "K"):
        for part in ("data", "indices", "indptr"):
            x, y = getattr(getattr(a, name), part), getattr(getattr(b, name), part)
            assert x.dtype == y.dtype and np.array_equal(x, y), (name, part)
    assert a.area == b.area and a.mesh.level == b.mesh.level
    assert np.array_equal(a.mesh.p, b.mesh.p) and np.array_equal(a.mesh.t, b.mesh.t)
    assert np.array_equal(a.mesh.element_region, b.mesh.element_region)
    assert all(np.array_equal(x, y) for x, y in zip(a.mesh.well_support, b.mesh.well_support))


@pytest.mark.parametrize("level", [0, 1])
def test_a_stored_discretization_is_the_computed_one_to_the_bit(tmp_path, level):
    g = load_geometry()
    computed = fem.discretize(g, level)
    fem.write_discretization(tmp_path / "d.npz", computed, g)
    assert_same(fem.read_discretization(tmp_path / "d.npz", g), computed)


def test_a_plant_on_the_stored_discretization_steps_as_on_the_computed(tmp_path,
                                                                      monkeypatch):
    raw = DEFAULT_GEOMETRY.read_bytes()
    # a geometry object of its own (another source name): the in-memory cache is by object
    fresh = parse_geometry(raw, tmp_path / "g.toml")
    monkeypatch.setattr(fem, "_store", tmp_path / "store")
    first = ReservoirModel(PlantParameters(), fresh)  # computed, and stored
    assert len(list((tmp_path / "store").glob("*.npz"))) == 1
    fem.discretization.cache_clear()
    second = ReservoirModel(PlantParameters(), fresh)  # read back
    assert second.disc is not first.disc
    assert_same(first.disc, second.disc)
    Q = np.linspace(-20.0, 20.0, first.n_wells)
    for _ in range(3):
        assert first.step(Q, 86400.0) and second.step(Q, 86400.0)
    assert np.array_equal(first.state.u, second.state.u)
    assert np.array_equal(first.state.R, second.state.R)
    assert np.array_equal(first.outputs(), second.outputs())


def test_a_damaged_or_foreign_file_is_computed_again(tmp_path):
    g, other = load_geometry(), parse_geometry(DEFAULT_GEOMETRY.read_bytes() + b"\n# edit\n")
    computed = fem.discretize(g, 0)
    path = tmp_path / "d.npz"
    fem.write_discretization(path, computed, g)
    assert fem.read_discretization(path, other) is None  # another geometry's
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # cut short
    assert fem.read_discretization(path, g) is None
    path.write_bytes(b"not an npz")
    assert fem.read_discretization(path, g) is None
    assert fem.read_discretization(tmp_path / "absent.npz", g) is None


def test_the_plant_fmu_carries_its_level_0(plant_fmu_path):
    g = load_geometry()
    with zipfile.ZipFile(plant_fmu_path) as z:
        stored = [n for n in z.namelist() if n.endswith(fem.built_name(g, 0))]
        assert len(stored) == 1 and "/reservoir/data/computed/" in stored[0]
        path = plant_fmu_path.parent / "stored.npz"
        path.write_bytes(z.read(stored[0]))
    assert_same(fem.read_discretization(path, g), fem.discretize(g, 0))


def test_a_warm_run_imports_neither_scikit_fem_nor_scipy_spatial(tmp_path, fmu_dir,
                                                                 plant_fmu_path,
                                                                 controller_fmu_path):
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    run = [sys.executable, "-X", "importtime", "-m", "cosim.cli", "run", "--stop", "30d",
           "--no-plots", "--quiet", "--fmus", str(fmu_dir), "--out", str(tmp_path / "out")]
    for _ in range(2):  # the first fills the caches
        done = subprocess.run(run, capture_output=True, text=True, env=env)
        assert done.returncode == 0, done.stderr[-2000:]
    imported = {line.rsplit("|", 1)[1].strip() for line in done.stderr.splitlines()
                if line.startswith("import time:")}
    assert "numpy" in imported and "scipy.sparse" in imported  # the measure works
    assert not {m for m in imported if m == "skfem" or m.startswith(("skfem.",
                                                                      "scipy.spatial"))}
