"""The plant's outputs against its pressure limits (u_lower, u_upper): the nodal extremes
and the exact areas of the P1 field below and above them."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from plant_fmu.model import LIMIT_OUTPUTS, PlantState, ReservoirModel, p1_area_below
from reservoir.parameters import PlantParameters

DAY = 86400.0


def _limits(model: ReservoirModel) -> dict[str, float]:
    out = model.outputs()
    return dict(zip(LIMIT_OUTPUTS, out[model.limits_index:]))


def _with_field(model: ReservoirModel, u: np.ndarray) -> ReservoirModel:
    model.state = PlantState(u=u, R=model.state.R, events=0.0)
    return model


def _clipped_area(polygon: np.ndarray, x_cut: float) -> float:
    """Area of the part of a simple polygon (vertices (k, 2), in order) with x < x_cut:
    the polygon clipped by one half-plane (Sutherland-Hodgman), then the shoelace."""
    kept = []
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        a_in, b_in = a[0] < x_cut, b[0] < x_cut
        if a_in:
            kept.append(a)
        if a_in != b_in:
            s = (x_cut - a[0]) / (b[0] - a[0])
            kept.append(a + s * (b - a))
    if len(kept) < 3:
        return 0.0
    x, y = np.array(kept).T
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_u_min_and_u_max_are_the_nodal_extremes():
    model = ReservoirModel()
    Q = np.linspace(-8.0, 6.0, model.n_wells)
    for _ in range(40):
        assert model.step(Q, 5 * DAY)
        got = _limits(model)
        assert got["u_min"] == np.min(model.state.u)
        assert got["u_max"] == np.max(model.state.u)
    names = model.output_names()
    assert names[model.limits_index:] == list(LIMIT_OUTPUTS)
    assert names[model.events_index] == "events"  # the earlier indices are unchanged


@pytest.mark.parametrize("refinement", [0, 1])
def test_areas_of_a_field_linear_in_x_are_the_outline_cut_at_the_level(refinement):
    """u = a + b x is linear on every triangle, so {u < L} is the reservoir left of the
    line x = (L - a)/b: the outline polygon clipped there, whatever the mesh."""
    model = ReservoirModel(PlantParameters(refinement=refinement))
    x = model.disc.mesh.mesh.p[0]
    outline = np.asarray(model.geometry.outline_km, float) * 1e3
    total = model.disc.area
    assert _clipped_area(outline, np.inf) == pytest.approx(total, rel=1e-12)
    a, b = 30e6, -1e3  # Pa and Pa/m: u falls from west to east, below 0 in the east
    _with_field(model, a + b * x)
    for x_cut in np.linspace(x.min(), x.max(), 13)[1:-1]:
        level = a + b * x_cut
        below = total - _clipped_area(outline, x_cut)  # u < L east of the cut (b < 0)
        assert model.area_below(model.state.u, level) == pytest.approx(below, rel=1e-10)
        assert model.area_above(model.state.u, level) == pytest.approx(total - below,
                                                                      rel=1e-10)
    # through the outputs: u_lower = 0 is crossed east of x = a / -b = 30 km
    got = _limits(model)
    assert got["area_below"] == pytest.approx(total - _clipped_area(outline, -a / b),
                                              rel=1e-10)
    assert got["area_above"] == 0.0  # the field never exceeds u_upper = 35 MPa (a = 30)


def test_areas_of_a_random_field_equal_a_fine_sub_triangulation():
    """Each triangle cut into 64^2 similar sub-triangles, the P1 field evaluated at their
    centroids: the count of sub-triangles below the level, times their area, converges
    to the exact area (measured 1.7e-4 to 1.8e-5 for levels with 7 % to 92 % of the field
    below; 3e-6 at 256^2; asserted 1e-3)."""
    model = ReservoirModel()
    rng = np.random.default_rng(3)
    u = rng.normal(20e6, 5e6, model.disc.n_nodes)
    corners = u[model.disc.mesh.mesh.t]  # (3, T)
    area = model._triangle_area
    n = 64
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    up = i + j < n  # the n(n+1)/2 upright and n(n-1)/2 inverted sub-triangles
    lo = i + j < n - 1
    bary = np.concatenate([  # barycentric centroids of the sub-triangles
        np.stack([(i[up] + 1 / 3), (j[up] + 1 / 3)], axis=1) / n,
        np.stack([(i[lo] + 2 / 3), (j[lo] + 2 / 3)], axis=1) / n])
    weights = np.column_stack([bary, 1 - bary.sum(axis=1)])  # (n^2, 3)
    assert len(weights) == n * n
    values = weights @ corners  # (n^2, T)
    for level in (15e6, 20e6, 25e6):
        fine = float(area @ (values < level).mean(axis=0))
        assert p1_area_below(corners, area, level) == pytest.approx(fine, rel=1e-3)
        fine_above = float(area @ (values > level).mean(axis=0))
        assert model.area_above(u, level) == pytest.approx(fine_above, rel=1e-3)
    assert p1_area_below(corners, area, u.min()) == 0.0
    assert p1_area_below(corners, area, np.nextafter(u.max(), np.inf)) == pytest.approx(
        model.disc.area, rel=1e-13)


def test_flat_and_degenerate_triangles():
    """A triangle flat at the level has nothing strictly below it; one with two equal
    corners takes the right branch."""
    area = np.array([2.0, 2.0, 2.0])
    corners = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
    # columns: flat at 1; corners 0, 0, 1; corners 0, 1, 1
    assert p1_area_below(corners, area, 1.0) == pytest.approx(0.0 + 2.0 + 2.0)
    assert p1_area_below(corners, area, 0.5) == pytest.approx(
        0.0 + 2 * (1 - 0.5**2) + 2 * 0.5**2)
    assert p1_area_below(corners, area, 0.0) == 0.0


def test_areas_are_reported_only_beyond_the_limits():
    """The default limits (0 and 35 MPa): a run that stays inside reports zero areas;
    limits moved inside the field's range report the exact areas."""
    model = ReservoirModel()
    Q = np.linspace(-4.0, 4.0, model.n_wells)
    for _ in range(30):
        assert model.step(Q, 10 * DAY)
    u = model.state.u
    assert 0 < u.min() and u.max() > 35e6  # injection raised some of the field
    got = _limits(model)
    assert got["area_below"] == 0.0
    assert got["area_above"] == model.area_above(u, 35e6) > 0
    lower, upper = np.quantile(u, [0.3, 0.7])
    inside = ReservoirModel(dataclasses.replace(model.params, u_lower=lower, u_upper=upper))
    inside.state = model.state
    got = _limits(inside)
    assert got["area_below"] == model.area_below(u, lower) > 0
    assert got["area_above"] == model.area_above(u, upper) > 0
    assert got["area_below"] + got["area_above"] < model.disc.area
    # the limits change no dynamics: the same step from the same state
    assert inside.step(Q, 10 * DAY) and model.step(Q, 10 * DAY)
    k = model.limits_index
    assert np.array_equal(inside.outputs()[:k], model.outputs()[:k])


@pytest.mark.parametrize("values, match", [
    ({"u_lower": 35e6}, "u_lower must be below u_upper"),
    ({"u_lower": 10e6, "u_upper": 5e6}, "u_lower must be below u_upper"),
    ({"u_lower": -1.0}, "u_lower"),
    ({"u_upper": float("inf")}, "u_upper must be a finite number"),
    ({"u_upper": 2e9}, "u_upper"),
])
def test_invalid_limits_are_refused_by_name(values, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(PlantParameters(), **values)
