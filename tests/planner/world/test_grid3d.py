"""The 3D grid's look-ups and the slices the 3D view reads (issue 22)."""

import numpy as np
import pytest

from planner.world.grid3d import Grid3D, horizontal_slice, trilinear, vertical_section

G = Grid3D.for_map(10.0, 6.0, 0.5, -4.0, 0.0, 1.0)
X, Y, Z = G.mesh()
F = 2.0 * X - 3.0 * Y + 5.0 * Z + 1.0  # linear: every interpolation is exact


def test_the_grid_spans_the_map_and_the_depth():
    assert G.shape == (5, 13, 21) and G.top == 0.0 and G.layer(-1.2) == 3
    assert trilinear(F, G, 3.3, 2.7, -1.6) == pytest.approx(2 * 3.3 - 3 * 2.7 - 5 * 1.6 + 1)
    assert trilinear(F, G, -5.0, 2.0, -9.0) == pytest.approx(2 * 0 - 6 + 5 * -4 + 1)  # clamped


def test_a_horizontal_slice_is_the_field_at_that_height():
    np.testing.assert_allclose(horizontal_slice(F, G, -2.0), F[2])
    np.testing.assert_allclose(horizontal_slice(F, G, -2.5), 2 * X[0] - 3 * Y[0] - 11.5)


def test_a_vertical_section_follows_the_polyline():
    s, pts, v = vertical_section(F, G, np.array([[1.0, 1.0], [7.0, 1.0], [7.0, 5.0]]), 0.5)
    assert s[-1] == pytest.approx(10.0) and v.shape == (5, len(s))
    np.testing.assert_allclose(pts[12], [7.0, 1.0])
    want = 2 * pts[:, 0] - 3 * pts[:, 1] + 1
    np.testing.assert_allclose(v, want[None, :] + 5 * G.zs[:, None])
