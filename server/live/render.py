"""Pure numpy/shapely drawing helpers for the live view (no viser here).

Arrays follow the library's grid convention: `a[iy, ix]` is the node at
(ix * res, iy * res), row 0 at the bottom, which is also how viser places an image
(`image[0, 0]` at world (0, 0)).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import shapely
from shapely.geometry import Polygon

WATER = np.array([205, 228, 244], np.uint8)
OBSTACLE = np.array([62, 66, 78], np.uint8)  # true obstacle cells (not yet known)
KNOWN = np.array([235, 120, 35], np.uint8)  # obstacle cells the sonar has revealed
RUN_COLOURS = [(230, 50, 50), (40, 90, 230), (250, 170, 0), (150, 60, 200)]


@functools.cache
def viridis() -> np.ndarray:
    """viridis as a 256 x 3 uint8 table (matplotlib imported at the first field drawn,
    not before the server answers)."""
    from matplotlib import colormaps

    return (colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


def colourise(values: np.ndarray, vmin: float, vmax: float) -> np.ndarray:
    """Map a scalar array to RGB with the viridis lookup table (NaN -> dark grey)."""
    span = max(vmax - vmin, 1e-12)
    v = np.nan_to_num((values - vmin) / span, nan=0.0)
    idx = np.clip(v * 255.0, 0, 255).astype(np.uint8)
    return viridis()[idx]


def field_range(kind: str, values: np.ndarray) -> tuple[float, float]:
    """Colour range of a field: h from 0 (on obstacles) to its maximum; t_c over the
    reachable water (the unreachable fill value is left out)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    if kind == "h":
        return 0.0, float(max(finite.max(), 1e-6))
    hi = float(finite.max())
    reach = finite[finite < hi * 0.999] if (finite >= hi * 0.999).mean() < 0.5 else finite
    return 0.0, float(reach.max() if reach.size else hi)


DIM = (np.arange(256, dtype=np.uint16) * 5 // 9 + 40).astype(np.uint8)  # unseen water


CONTOUR = np.array([25, 20, 30], np.uint8)  # the barrier's d = d_clip line


def clip_contour(h: np.ndarray) -> np.ndarray:
    """A line two nodes wide just outside the barrier's band: the nodes where h is flat
    at 1 beside a node where h < 1, and their flat neighbours (d = d_clip for MPC-FMCBF's
    h = min(d / d_clip, 1); for the APF barrier, flat beyond rho0, one cell by default,
    a ring one to two cells from the obstacles: its band itself lies between a boundary
    node and its neighbour, too thin for any pixel)."""
    band = np.isfinite(h) & (h < 1.0 - 1e-9)
    flat = np.isfinite(h) & ~band
    edge = _beside(flat, band)
    return edge | _beside(flat, edge)


def _beside(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Nodes of `a` with a 4-neighbour in `b`."""
    out = np.zeros(a.shape, bool)
    out[1:, :] |= a[1:, :] & b[:-1, :]
    out[:-1, :] |= a[:-1, :] & b[1:, :]
    out[:, 1:] |= a[:, 1:] & b[:, :-1]
    out[:, :-1] |= a[:, :-1] & b[:, 1:]
    return out


def ground_image(occ: np.ndarray, known: np.ndarray | None = None,
                 seen: np.ndarray | None = None, field: np.ndarray | None = None,
                 vrange: tuple[float, float] | None = None,
                 contour: np.ndarray | None = None) -> np.ndarray:
    """The map as an RGB image (ny, nx, 3): water or a colour-mapped field, obstacle
    cells, the cells the sonar has revealed, unseen water dimmed and the `contour`
    pixels (the barrier's d_clip line) dark."""
    if field is not None:
        lo, hi = vrange if vrange is not None else (float(np.nanmin(field)),
                                                    float(np.nanmax(field)))
        rgb = colourise(field, lo, hi)
    else:
        rgb = np.empty(occ.shape + (3,), np.uint8)
        rgb[:] = WATER
    # whole-array selects: faster than boolean-mask assignment on a 501 x 501 image
    if seen is not None:
        rgb = np.where(seen[..., None], rgb, DIM[rgb])
    if contour is not None:
        rgb = np.where(contour[..., None], CONTOUR, rgb)
    rgb = np.where(occ[..., None], np.array(OBSTACLE, np.uint8), rgb)
    if known is not None:
        rgb = np.where((known & occ)[..., None], np.array(KNOWN, np.uint8), rgb)
    return rgb


def colour_bar(width: int = 256, height: int = 14) -> np.ndarray:
    """A horizontal viridis colour bar for the legend."""
    idx = np.linspace(0, 255, width).astype(np.uint8)
    return np.repeat(viridis()[idx][None, :, :], height, axis=0)


def disk_mask(shape: tuple[int, int], res: float, x: float, y: float, radius: float,
              out: np.ndarray | None = None) -> np.ndarray:
    """Set the nodes within `radius` of (x, y) in a boolean (ny, nx) mask (in place)."""
    ny, nx = shape
    out = np.zeros(shape, bool) if out is None else out
    i0, i1 = max(0, int((x - radius) / res)), min(nx, int((x + radius) / res) + 2)
    j0, j1 = max(0, int((y - radius) / res)), min(ny, int((y + radius) / res) + 2)
    if i0 >= i1 or j0 >= j1:
        return out
    X = np.arange(i0, i1) * res - x
    Y = np.arange(j0, j1) * res - y
    out[j0:j1, i0:i1] |= X[None, :] ** 2 + Y[:, None] ** 2 <= radius**2
    return out


def triangulate(geom) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) at z = 0 and faces (m, 3) of a (multi)polygon, concave parts and
    holes included (constrained Delaunay triangulation, so no triangle leaves the shape).
    """
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(geom))
    verts, faces = [], []
    for k, tri in enumerate(tris):
        xy = np.asarray(tri.exterior.coords)[:3]
        # counter-clockwise so the faces point up (+z) at the top-down camera
        if (xy[1, 0] - xy[0, 0]) * (xy[2, 1] - xy[0, 1]) - \
                (xy[1, 1] - xy[0, 1]) * (xy[2, 0] - xy[0, 0]) < 0:
            xy = xy[::-1]
        verts.append(xy)
        faces.append([3 * k, 3 * k + 1, 3 * k + 2])
    if not verts:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    v = np.concatenate(verts)
    v3 = np.column_stack([v, np.zeros(len(v))]).astype(np.float32)
    return v3, np.asarray(faces, np.uint32)


def outline_segments(geom, z: float = 0.0, tol: float = 0.0) -> np.ndarray:
    """Boundary edges of a (multi)polygon as line segments (n, 2, 3); with `tol` (metres),
    simplified so that no edge strays further than that from the true boundary."""
    if tol > 0:
        geom = geom.simplify(tol, preserve_topology=True)
    segs = []
    for ring in shapely.get_rings(shapely.get_parts(geom)):
        xy = np.asarray(ring.coords)
        segs.append(np.stack([xy[:-1], xy[1:]], axis=1))
    if not segs:
        return np.zeros((0, 2, 3), np.float32)
    s = np.concatenate(segs)
    return np.concatenate([s, np.full(s.shape[:2] + (1,), z)], axis=2).astype(np.float32)


def polyline_segments(xy: np.ndarray, z: float = 0.0, tol: float = 0.0) -> np.ndarray:
    """Consecutive points (n, 2) as line segments (n - 1, 2, 3); with `tol` (metres), the
    points whose removal moves the line by at most that are left out (Douglas-Peucker;
    the ends are kept)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    if len(xy) < 2:
        xy = np.concatenate([xy, xy]) if len(xy) else np.zeros((2, 2))
    else:
        xy = simplified(xy, tol)
    s = np.stack([xy[:-1], xy[1:]], axis=1)
    return np.concatenate([s, np.full(s.shape[:2] + (1,), z)], axis=2).astype(np.float32)


def simplified(xy: np.ndarray, tol: float) -> np.ndarray:
    """A polyline (n, 2) without the points whose removal moves it by at most `tol`
    metres (Douglas-Peucker; the ends kept; as it is for tol <= 0 or 2 points or fewer)."""
    if tol <= 0 or len(xy) <= 2:
        return xy
    return shapely.get_coordinates(shapely.simplify(shapely.linestrings(xy), tol,
                                                    preserve_topology=False))


def arc_segments(radius: float, tol: float, most: int = 72) -> int:
    """Chords enough for a circle of `radius` to stray at most `tol` from the true circle
    (the sagitta r (1 - cos(pi / n)) <= tol), between 8 and `most`."""
    if tol <= 0:
        return most
    if radius <= tol:
        return 8
    return int(min(most, max(8, math.ceil(math.pi / math.acos(1.0 - tol / radius)))))


def ring_segments(radius: float, n: int = 72, z: float = 0.0, tol: float = 0.0) -> np.ndarray:
    """A circle of `radius` about the origin as `n` chords, or with `tol` (metres) as few
    as keep it within `tol` of the true circle (`arc_segments`, at most `n`)."""
    if tol > 0:
        n = arc_segments(radius, tol, n)
    a = np.linspace(0, 2 * math.pi, n + 1)
    return polyline_segments(np.column_stack([radius * np.cos(a), radius * np.sin(a)]), z)


def obstacle_outline(obs, geom, z: float = 0.0, tol: float = 0.0) -> np.ndarray:
    """The outline of one obstacle (`geom`, its `obstacle_geometry`) as line segments
    within `tol` metres of the true shape: a circle as just enough chords, a polygon
    simplified."""
    if obs.kind == "circle" and tol > 0:
        c = geom.centroid
        s = ring_segments(obs.radius, 128, z, tol)
        s[:, :, 0] += c.x
        s[:, :, 1] += c.y
        return s
    return outline_segments(geom, z, tol)


def disc_mesh(radius: float, n: int = 32, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A filled disc centred at the origin."""
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    v = np.column_stack([np.r_[0.0, radius * np.cos(a)], np.r_[0.0, radius * np.sin(a)],
                         np.full(n + 1, z)]).astype(np.float32)
    f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)], np.uint32)
    return v, f


def vehicle_mesh(length: float, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """An arrowhead pointing along +x, centred at the origin."""
    v = np.array([[length * 0.6, 0, z], [-length * 0.4, length * 0.35, z],
                  [-length * 0.2, 0, z], [-length * 0.4, -length * 0.35, z]], np.float32)
    return v, np.array([[0, 1, 2], [0, 2, 3]], np.uint32)


def arrow_segments(x: float, y: float, dx: float, dy: float, z: float = 0.0) -> np.ndarray:
    """An arrow from (x, y) along (dx, dy) with a head (3 segments)."""
    n = math.hypot(dx, dy)
    if n == 0:
        return np.zeros((0, 2, 3), np.float32)
    ux, uy = dx / n, dy / n
    hx, hy = x + dx, y + dy
    head = 0.3 * n
    pts = [[(x, y), (hx, hy)]]
    for s in (1, -1):
        ax = hx - head * (ux * math.cos(0.5) - s * uy * math.sin(0.5))
        ay = hy - head * (uy * math.cos(0.5) + s * ux * math.sin(0.5))
        pts.append([(hx, hy), (ax, ay)])
    a = np.asarray(pts, float)
    return np.concatenate([a, np.full(a.shape[:2] + (1,), z)], axis=2).astype(np.float32)


def yaw_wxyz(psi: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by psi about +z."""
    return (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))


def simple_polygon(points: list[tuple[float, float]]) -> str | None:
    """None if the points form a simple polygon, else the reason in words."""
    if len(points) < 3:
        return "a polygon needs at least 3 vertices"
    poly = Polygon(points)
    if not poly.is_valid:
        return "the edges cross each other: click the vertices in order around the shape"
    if poly.area <= 0:
        return "the polygon has no area"
    return None


SCREEN_PX = 800  # the map spans at most ~800 screen pixels at the default camera
# Screen pixels a drawn outline, ring or trail may stray from the true shape. Software
# WebGL (SwiftShader) pays for every line segment each redraw, so curves are drawn with
# as few chords as keep them within this (see docs/live.md, Performance).
PX_TOL = 0.5
MAX_IMAGE_PX = 512  # the ground image's longest side (a 1,001 x 1,001 grid: 501 x 501)
TILE_PX = 128  # an image larger than two tiles a side is sent as tiles of this side


def image_stride(shape: tuple[int, int], max_px: int = MAX_IMAGE_PX) -> int:
    """Node stride that keeps a (ny, nx) grid's image within `max_px` on its long side."""
    return max(1, -(-max(shape) // max_px))


def tile_edges(n: int, tile: int = TILE_PX) -> list[int]:
    """Pixel edges of the tiles along one side of an n-pixel image: one tile up to two
    tiles' length, else tiles of `tile` pixels (the last one shorter)."""
    if n <= 2 * tile:
        return [0, n]
    return list(range(0, n, tile)) + [n]


def pool(a: np.ndarray, stride: int, how: str = "any") -> np.ndarray:
    """Blocks of `stride` x `stride` nodes reduced to one ("any" for masks, "min" for a
    field whose low values matter, "first" for a plain sample); edges padded."""
    if stride == 1:
        return a
    if how == "first":
        return a[::stride, ::stride]
    # stride^2 strided slices combined elementwise: far faster than a reduction over
    # small axes (~10 ms instead of 87 ms for the four arrays of a 1,001 x 1,001 grid);
    # a slice shorter at the far edge leaves those blocks to the nodes they do have
    op = np.logical_or if how == "any" else np.fmin  # fmin: NaN only where all are NaN
    out = a[::stride, ::stride].copy()
    for i in range(stride):
        for j in range(stride):
            if i or j:
                part = a[i::stride, j::stride]
                view = out[:part.shape[0], :part.shape[1]]
                op(view, part, out=view)
    return out
