"""Geometry file validation: every error names what is wrong."""
from __future__ import annotations

import re

import pytest

from reservoir.geometry import DEFAULT_GEOMETRY, GeometryError, load_geometry
from reservoir.mesh import build_mesh


def edited(tmp_path, old, new, count=1):
    text = DEFAULT_GEOMETRY.read_text()
    assert old in text
    path = tmp_path / "g.toml"
    path.write_text(text.replace(old, new, count))
    return path


def test_default_geometry_is_groningen_like():
    g = load_geometry()
    assert g.n_wells == 29 and g.n_pressure_regions == 5
    mesh = build_mesh(g)
    assert 400 <= mesh.n_elements <= 500  # paper appendix B: 446 triangles


def test_refinement_splits_every_triangle_into_four():
    g = load_geometry()
    assert build_mesh(g, 2).n_elements == 16 * build_mesh(g, 0).n_elements


@pytest.mark.parametrize("old,new,message", [
    ('position = [12.5, 27.5]', 'position = [60.0, 27.5]', "wells \\['W01'\\] lie outside"),
    ('center = [18.5, 28.5]', 'center = [6.0, 23.5]', "'Ten Boer' and 'Appingedam' overlap"),
    ('name = "W02"', 'name = "W01"', "duplicate names \\['W01'\\]"),
    ('floor = 0.05', 'floor = 0.0', "floor must be in"),
    ('radius = 3.5', 'radius = -1', "radius: expected a positive number"),
    ('edge_length = 2.14', 'edge_length = "big"', "mesh: edge_length"),
])
def test_invalid_geometry_is_named(tmp_path, old, new, message):
    with pytest.raises(GeometryError, match=message):
        load_geometry(edited(tmp_path, old, new))


def test_region_without_well_is_refused(tmp_path):
    # Move Veendam's two wells out of its circle.
    path = edited(tmp_path, "position = [16.2, 5.2]", "position = [21.0, 12.0]")
    text = path.read_text().replace("position = [18.0, 3.8]", "position = [24.0, 12.0]")
    path.write_text(text)
    with pytest.raises(GeometryError, match="'Veendam' holds no well"):
        load_geometry(path)


def test_malformed_toml_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("outline = [[0, 0], [1,")
    with pytest.raises(GeometryError, match=re.escape(str(path)) + ".*not valid TOML"):
        load_geometry(path)


def test_a_file_is_read_again_once_its_content_changes(tmp_path):
    # geometries are kept by the sha256 of the file's bytes: the same content is one
    # object (the plant's matrices are kept per object), an edit is read anew
    path = edited(tmp_path, "floor = ", "floor = ")
    first = load_geometry(path)
    assert load_geometry(path) is first
    text = path.read_text()
    path.write_text(text.replace("[[wells]]", "[[wells]]\n# an edit", 1))
    again = load_geometry(path)
    assert again is not first and again.digest != first.digest
    path.write_text(text)
    assert load_geometry(path).digest == first.digest


def test_the_region_checks_see_on_each_bounding_box_what_the_whole_grid_sees():
    """_check_regions tests each region on the grid points of its bounding box only: the
    same points, circles and polygons (a concave one among them), as the whole grid."""
    import numpy as np

    from reservoir.geometry import Region, _grid_points_in
    g = load_geometry(DEFAULT_GEOMETRY)
    lo, hi = g.outline_km.min(axis=0), g.outline_km.max(axis=0)
    xs, ys = np.arange(lo[0], hi[0], 0.1), np.arange(lo[1], hi[1], 0.1)
    gx, gy = np.meshgrid(xs, ys)
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    c = grid.mean(axis=0)
    concave = Region("L", polygon=c + np.array([[0, 0], [6, 0], [6, 2], [2, 2], [2, 6], [0, 6]]))
    edge = Region("on the grid's lines", center=(float(xs[40]), float(ys[30])), radius=2.0)
    for region in [*g.pressure_regions, concave, edge]:
        index, points = _grid_points_in(region, xs, ys)
        whole = region.contains(grid)
        assert np.array_equal(index, np.flatnonzero(whole)), region.name
        assert np.array_equal(points, grid[whole]), region.name
