"""Shared fixtures: FMUs built once per test session into a temporary folder."""
from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    """The CLI keeps spin-ups and library-default FMUs in the user's cache folder; the
    tests (and the cosim processes they start, which inherit it) use their own."""
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def plant_fmu_path(fmu_dir):
    from plant_fmu.build import build_plant_fmu
    return build_plant_fmu(fmu_dir)


RECTANGLE_TOML = """
name = "rectangle for closed-form tests"
outline = [[0.0, 0.0], [20.0, 0.0], [20.0, 10.0], [0.0, 10.0]]
[mesh]
edge_length = {edge}
[[pressure_regions]]
name = "A"
center = [5.0, 5.0]
radius = 2.5
[seismicity_region]
name = "rest"
[density]
center = [10.0, 5.0]
width = 3.0
floor = 0.1
[[wells]]
name = "in A"
position = [5.0, 5.0]
[[wells]]
name = "in rest"
position = [15.0, 5.0]
"""


@pytest.fixture
def rectangle_geometry(tmp_path):
    """A 20 km x 10 km rectangle: closed-form Neumann eigenfunctions cos(pi x / L)."""
    from reservoir.geometry import load_geometry

    def make(edge=2.0):
        path = tmp_path / f"rectangle_{edge}.toml"
        path.write_text(RECTANGLE_TOML.format(edge=edge))
        return load_geometry(path)
    return make


@pytest.fixture(scope="session")
def controller_fmu_path(fmu_dir):
    from controller_fmu.build import build_controller_fmu
    return build_controller_fmu(fmu_dir)


@pytest.fixture(scope="session")
def short_scenario():
    """Scenario 1 over one year from a coarse (30-day) spin-up: fast, still the full loop."""
    from dataclasses import replace

    from cosim.scenarios.reader import load_scenario
    s = load_scenario("scenario-1").with_options(duration=365 * 86400.0)
    return replace(s, spin_up_step=30 * 86400.0, transient=90 * 86400.0)
