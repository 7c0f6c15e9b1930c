"""The work behind /api/fields, off the event loop and out of the server's process.

A field request of a large world (FMM on ~250,000 nodes, then three arrays of that size
as JSON or a picture) takes seconds of CPU and hundreds of MB. `render` runs in the
fields' own lane of worker processes (server/jobs/lane.py; AUV_FIELDS_WORKERS, apart
from the job workers, so a running job never delays it and it never delays a job),
which also builds the response body; the server only passes bytes on, and its memory
comes back when the request is done. At most AUV_FIELDS_CONCURRENCY requests are
computed or waiting at once; one more gets 503 with Retry-After at once instead of
queueing without bound.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np

from server.jobs.worker import field_arrays


def _array(a: np.ndarray) -> dict[str, Any]:
    a = np.asarray(a, dtype=float)
    values = [[v if math.isfinite(v) else None for v in row] for row in a.round(6).tolist()]
    return {"shape": list(a.shape), "values": values}


def _png(name: str, scenario: dict[str, Any], f: dict[str, Any], which: str) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    g = f["grid"]
    values = np.asarray(f[which], dtype=float)
    ny, nx = values.shape
    extent = (g.x0 - g.res / 2, g.x0 + (nx - 0.5) * g.res,
              g.y0 - g.res / 2, g.y0 + (ny - 0.5) * g.res)
    fig = Figure(figsize=(6.4, 5.6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    shown = np.ma.masked_invalid(values)
    cmap = {"arrival_time": "viridis", "barrier": "magma", "known": "Greys"}[which]
    im = ax.imshow(shown, origin="lower", extent=extent, cmap=cmap, interpolation="nearest")
    fig.colorbar(im, ax=ax, label={"arrival_time": "arrival time T (m)",
                                   "barrier": "barrier h", "known": "known obstacle"}[which])
    start, goal = scenario["start"], scenario["goal"]
    ax.plot([start["x"]], [start["y"]], "o", color="white", mec="black")
    ax.plot([goal["x"]], [goal["y"]], "*", color="gold", mec="black", ms=12)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{name}: {which} at t = {f['t']:g} s")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def render(payload: dict[str, Any]) -> tuple[str, bytes]:
    """`{"scenario", "t", "png": bool, "field"}` -> (media type, response body)."""
    import json

    f = field_arrays(payload)
    sc = payload["scenario"]
    if payload.get("png"):
        return "image/png", _png(sc.get("name", "unnamed"), sc, f, payload["field"])
    g = f["grid"]
    body = {"scenario": sc.get("name", "unnamed"), "t": float(f["t"]),
            "d_clip": float(f["d_clip"]),
            "grid": {"x0": g.x0, "y0": g.y0, "resolution": g.res, "shape": list(g.shape)},
            "arrival_time": _array(f["arrival_time"]), "barrier": _array(f["barrier"]),
            "known": _array(f["known"])}
    return "application/json", json.dumps(body, separators=(",", ":")).encode()
