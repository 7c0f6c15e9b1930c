"""How a run's result is stored and read back: metrics as JSON with a CRC-32, the
trajectory as float64 columns cut in 64 KiB chunks, each a row of `traj_chunks` with its
own CRC-32, so that a damaged record is found when it is read (and said to be damaged,
not busy).

A trajectory `{"t": [...], "x": [...], ...}` of n samples in k columns is the block of
k*n little-endian float64 (column after column) of `traj_bytes` bytes; the run keeps
`traj_keys` (the column names), `samples` (n), `traj_stride` and `recorded`. Reading a
page of it (`offset`, `limit`) fetches only the chunks that hold those samples (a few
hundred kB at most): no JSON of the whole trajectory is ever decoded or built, and no
long blob is walked or copied. A trajectory over the run's storage bound
(AUV_MAX_RUN_RESULT_BYTES) is kept thinned to every `stride`-th sample (and the last);
`stride` says so.
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from server.jobs.sqlite import RecordDamaged

F8 = np.dtype("<f8")


def dumps(v: Any) -> str:
    return json.dumps(v, separators=(",", ":"), allow_nan=False)


CHUNK = 64 * 1024  # bytes of a trajectory block in one row of traj_chunks


def crc(data: str | bytes | None) -> int | None:
    if data is None:
        return None
    return zlib.crc32(data.encode() if isinstance(data, str) else data)


def chunks(block: bytes | None) -> list[tuple[int, bytes, int]]:
    """(k, bytes, CRC-32) of each CHUNK of a trajectory block."""
    if not block:
        return []
    return [(k, block[i:i + CHUNK], zlib.crc32(block[i:i + CHUNK]))
            for k, i in enumerate(range(0, len(block), CHUNK))]


def loads(text: str | bytes | None, what: str, checksum: int | None = None) -> Any:
    """Decoded JSON of a stored column, or RecordDamaged naming `what`."""
    if text is None:
        return None
    if isinstance(text, bytes):  # read with the bytes text factory
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise RecordDamaged(what, "not UTF-8 text") from None
    if checksum is not None and crc(text) != checksum:
        raise RecordDamaged(what, "it does not match its checksum")
    try:
        return json.loads(text)
    except ValueError:
        raise RecordDamaged(what, "not valid JSON") from None


@dataclass
class Encoded:
    """A trajectory ready for the store."""

    keys: str | None  # JSON list of column names; None: kept as JSON in `json_text`
    block: bytes | None
    samples: int
    stride: int
    recorded: int  # samples the run recorded (samples x stride, about)
    json_text: str | None = None

    @property
    def nbytes(self) -> int:
        return len(self.block or b"") + len(self.json_text or "")


def encode(traj: dict[str, Any] | None, max_bytes: int) -> Encoded:
    """A trajectory as columns of float64, thinned to fit `max_bytes`."""
    if not traj:
        return Encoded("[]", b"", 0, 1, 0)
    keys = list(traj)
    columns = [traj[k] for k in keys]
    n = len(columns[0]) if isinstance(columns[0], list) else -1
    try:
        if n < 0 or any(not isinstance(c, list) or len(c) != n for c in columns):
            raise ValueError("ragged")
        a = np.asarray(columns, dtype=F8)
    except (ValueError, TypeError):  # not columns of numbers: kept as it is
        text = dumps(traj)
        return Encoded(None, None, 0, 1, 0, json_text=text)
    stride = 1
    per_sample = 8 * len(keys)
    if n * per_sample > max_bytes:
        keep = max(2, max_bytes // per_sample)
        stride = math.ceil((n - 1) / (keep - 1))
        idx = np.arange(0, n, stride)
        if idx[-1] != n - 1:
            idx = np.append(idx[: keep - 1], n - 1)
        a = a[:, idx]
    return Encoded(dumps(keys), np.ascontiguousarray(a).tobytes(), a.shape[1], stride, n)


Chunks = Callable[[int, int], list[tuple[int, bytes, int | None]]]
"""(first, last) -> the stored chunks first..last of a run's block: (k, bytes, CRC-32)."""


def _read(fetch: Chunks, size: int, start: int, end: int, what: str) -> bytes:
    """Bytes [start, end) of the block, from its chunks, each checked against its CRC."""
    first, last = start // CHUNK, (end - 1) // CHUNK
    got = fetch(first, last)
    if [k for k, _, _ in got] != list(range(first, last + 1)):
        raise RecordDamaged(what, "chunks of its trajectory are missing")
    for k, data, check in got:
        want = min(CHUNK, size - k * CHUNK)
        if len(data) != want or (check is not None and zlib.crc32(data) != check):
            raise RecordDamaged(what, "its trajectory does not match its checksum")
    block = b"".join(data for _, data, _ in got)
    return block[start - first * CHUNK:end - first * CHUNK]


def page(row: dict[str, Any], what: str, offset: int, limit: int, fetch: Chunks
         ) -> tuple[dict[str, list[float | None]] | None, dict[str, Any] | None]:
    """Samples [offset, offset + limit) of a stored trajectory and what the page is:
    {"offset", "limit", "samples", "stride", "recorded"}; (None, None) without one."""
    if row.get("traj_keys") is not None:
        keys = loads(row["traj_keys"], what)
        n = row.get("samples") or 0
        size = row.get("traj_bytes") or 0
        if not isinstance(keys, list) or size != 8 * n * len(keys):
            raise RecordDamaged(what, "its trajectory has the wrong size")
        if not keys:
            return None, None
        a, b = min(offset, n), min(n, offset + limit)
        part = {}
        for i, k in enumerate(keys):
            data = _read(fetch, size, 8 * (i * n + a), 8 * (i * n + b), what) if b > a else b""
            part[k] = _finite(np.frombuffer(data, dtype=F8))
        info = {"offset": offset, "limit": limit, "samples": n,
                "stride": row.get("traj_stride") or 1, "recorded": row.get("recorded") or n}
        return part, info
    traj = loads(row.get("trajectory"), what)  # a store written before version 3
    if not traj:
        return None, None
    n = max((len(v) for v in traj.values() if isinstance(v, list)), default=0)
    part = {k: (v[offset:offset + limit] if isinstance(v, list) else v) for k, v in traj.items()}
    return part, {"offset": offset, "limit": limit, "samples": n, "stride": 1, "recorded": n}


def _finite(a: np.ndarray) -> list[float | None]:
    """The values as a list, None where not finite (JSON has no NaN)."""
    if np.isfinite(a).all():
        return a.tolist()
    return [v if math.isfinite(v) else None for v in a.tolist()]


def estimate_bytes(max_time: float, step: float, columns: int = 6) -> int:
    """The most a run can store that records a sample every `step` simulated seconds
    (its planner step) up to `max_time` (and the first): `columns` float64 each, plus
    its metrics."""
    return (int(max_time / step) + 2) * 8 * columns + METRICS_BYTES


METRICS_BYTES = 4096  # a run's metrics as JSON, generously
