"""What the 3D view draws, as plain numpy (no viser): the seabed mesh, obstacles as
solid prisms, the sonar's volume as a wireframe, a 3D polyline thinned to a tolerance,
the barrier field's horizontal slice and vertical section as images, and where the
section's image stands.

Every builder is a pure function of the scenario's geometry or a field snapshot, so
the tests compare them with the core's own (`Seabed.height`,
`planner.world.grid3d.horizontal_slice` / `vertical_section`).
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from planner.world.geometry3d import z_extent
from planner.world.grid3d import Grid3D, horizontal_slice, vertical_section
from server.live import render

MAX_SEABED_SIDE = 81  # lattice nodes a side of the seabed mesh at most (decimated beyond)
SOLID = np.array([40, 40, 48], np.uint8)  # inside an obstacle (h = 0) on a field image


def seabed_lattice(width: float, height: float, res: float,
                   max_side: int = MAX_SEABED_SIDE) -> tuple[np.ndarray, np.ndarray]:
    """The (x, y) of the seabed mesh's lattice: the map's nodes, every k-th (and the
    far edge) so that neither side has more than `max_side` nodes."""

    def axis(length: float) -> np.ndarray:
        n = int(round(length / res)) + 1
        step = max(1, math.ceil((n - 1) / (max_side - 1)))
        idx = np.unique(np.r_[np.arange(0, n, step), n - 1])
        return np.minimum(idx * res, length)

    return axis(width), axis(height)


def seabed_mesh(seabed, width: float, height: float, res: float, bottom: float,
                max_side: int = MAX_SEABED_SIDE) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and faces (m, 3) of the seabed over the map: its height
    (`Seabed.height`, not below the grid's `bottom`) at the lattice's nodes, two
    triangles a cell, facing up."""
    xs, ys = seabed_lattice(width, height, res, max_side)
    X, Y = np.meshgrid(xs, ys)
    Z = np.maximum(seabed.height(X, Y), bottom)
    v = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]).astype(np.float32)
    ny, nx = X.shape
    i = (np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]).ravel()
    f = np.concatenate([np.column_stack([i, i + 1, i + nx + 1]),
                        np.column_stack([i, i + nx + 1, i + nx])]).astype(np.uint32)
    return v, f


def prism_mesh(geom, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed solid: the (multi)polygon `geom` between heights z0 and z1 (its top, its
    bottom and its side walls, holes included)."""
    tv, tf = render.triangulate(geom)
    if len(tv) == 0 or z1 <= z0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    top, bot = tv.copy(), tv.copy()
    top[:, 2], bot[:, 2] = z1, z0
    verts, faces = [top, bot], [tf, tf[:, ::-1] + len(tv)]
    n = 2 * len(tv)
    for ring in shapely.get_rings(shapely.get_parts(geom)):
        xy = np.asarray(ring.coords)[:, :2]
        if len(xy) < 3:
            continue
        m = len(xy) - 1  # closed ring: the last point repeats the first
        a, b = xy[:-1], xy[1:]
        quad = np.concatenate([np.column_stack([a, np.full(m, z0)]),
                               np.column_stack([b, np.full(m, z0)]),
                               np.column_stack([b, np.full(m, z1)]),
                               np.column_stack([a, np.full(m, z1)])])
        k = np.arange(m)
        # outward for a counter-clockwise exterior (shapely's rings may run either way:
        # the walls are drawn double-sided)
        faces.append(np.concatenate([np.column_stack([n + k, n + m + k, n + 2 * m + k]),
                                     np.column_stack([n + k, n + 2 * m + k, n + 3 * m + k])]))
        verts.append(quad)
        n += 4 * m
    return np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.uint32)


def obstacle_extent(obs, bottom: float, top: float) -> tuple[float, float]:
    """An obstacle's drawn heights: its `z_min` / `z_max`, the grid's bottom and the
    surface where absent (it spans seabed to surface; the seabed hides what lies under
    it)."""
    lo, hi = z_extent(obs)
    return max(lo, bottom), min(hi, top)


def sonar_wireframe(rng: float, aperture: float, n: int = 24, meridians: int = 6
                    ) -> np.ndarray:
    """Line segments (k, 2, 3) around the origin outlining the sonar's volume: the ball
    of radius `rng` within `aperture` (rad) above and below the horizontal plane: the
    rim at the horizon, the two rims at +-aperture, meridian arcs between them and, for
    an aperture under pi/2, the cones' edges back to the vehicle."""
    ap = min(max(aperture, 0.0), math.pi / 2)
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    segs = []

    def ring(elev: float) -> None:
        r, z = rng * math.cos(elev), rng * math.sin(elev)
        p = np.column_stack([r * np.cos(a), r * np.sin(a), np.full(n + 1, z)])
        segs.append(np.stack([p[:-1], p[1:]], axis=1))

    ring(0.0)
    if ap > 1e-6:
        if ap < math.pi / 2 - 1e-6:
            ring(ap)
            ring(-ap)
        e = np.linspace(-ap, ap, 9)
        for k in range(meridians):
            az = 2 * math.pi * k / meridians
            p = np.column_stack([rng * np.cos(e) * math.cos(az), rng * np.cos(e) * math.sin(az),
                                 rng * np.sin(e)])
            segs.append(np.stack([p[:-1], p[1:]], axis=1))
            if ap < math.pi / 2 - 1e-6:
                for end in (p[0], p[-1]):
                    segs.append(np.stack([np.zeros(3), end])[None])
    return np.concatenate(segs).astype(np.float32)


def thin(points: np.ndarray, tol: float) -> np.ndarray:
    """The points of a 3D polyline (n, 3) that keep it within `tol` (m) of the whole
    (Douglas-Peucker, iterative), first and last always kept."""
    p = np.asarray(points, float)
    if len(p) <= 2 or tol <= 0:
        return p
    keep = np.zeros(len(p), bool)
    keep[[0, -1]] = True
    stack = [(0, len(p) - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, b = p[i], p[j]
        ab = b - a
        L = float(ab @ ab)
        q = p[i + 1:j] - a
        if L > 0:
            t = np.clip(q @ ab / L, 0.0, 1.0)
            d = np.linalg.norm(q - t[:, None] * ab, axis=1)
        else:
            d = np.linalg.norm(q, axis=1)
        k = int(np.argmax(d))
        if d[k] > tol:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return p[keep]


def polyline3(points: np.ndarray) -> np.ndarray:
    """Segments (n - 1, 2, 3) joining consecutive points (n, 3)."""
    p = np.asarray(points, np.float32)
    if len(p) < 2:
        return np.zeros((0, 2, 3), np.float32)
    return np.stack([p[:-1], p[1:]], axis=1)


def field_rgb(values: np.ndarray) -> np.ndarray:
    """A barrier field's values as RGB: viridis from 0 to 1 (h's range), obstacle nodes
    (h <= 0) dark."""
    v = np.asarray(values, float)
    rgb = render.colourise(np.clip(v, 0.0, 1.0), 0.0, 1.0)
    return np.where((v <= 0.0)[..., None], SOLID, rgb)


def slice_values(h: np.ndarray, grid: Grid3D, z: float) -> np.ndarray:
    """The barrier at height z on the plane's nodes (ny, nx): the core's
    `horizontal_slice`."""
    return horizontal_slice(h, grid, z)


def route(sc) -> np.ndarray:
    """The route the section follows: start to goal in the plane (2, 2)."""
    return np.array([[sc.start.x, sc.start.y], [sc.goal.x, sc.goal.y]], float)


def section_values(h: np.ndarray, grid: Grid3D, xy: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, points, values (nz, k)) of the barrier on the vertical section over `xy`:
    the core's `vertical_section`."""
    return vertical_section(h, grid, xy)


def section_pose(xy: np.ndarray, bottom: float, top: float
                 ) -> tuple[tuple[float, float, float], tuple[float, float, float, float],
                            float, float]:
    """Where an image of the section over the straight segment `xy` (2, 2) stands:
    (centre, wxyz, width, height). The image's columns run from xy[0] to xy[1], its
    rows from `bottom` (row 0) up to `top`: the image's plane (x right, y up) turned
    upright (90 deg about x), then about z to the segment's direction."""
    (x0, y0), (x1, y1) = xy
    a = math.atan2(y1 - y0, x1 - x0)
    c, s = math.cos(a / 2), math.sin(a / 2)
    r = math.sqrt(0.5)
    # q = q_z(a) * q_x(90 deg)
    wxyz = (c * r, c * r, s * r, s * r)
    centre = ((x0 + x1) / 2, (y0 + y1) / 2, (bottom + top) / 2)
    return centre, wxyz, math.hypot(x1 - x0, y1 - y0), top - bottom
