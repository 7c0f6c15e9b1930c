"""The machine a study ran on and its load while it ran, measured (for the report's
header): CPU model and count, memory, Python; the 1-minute load average sampled by a
background thread every `period` seconds."""

from __future__ import annotations

import os
import platform
import threading
from typing import Any


def describe() -> dict[str, Any]:
    """CPU model (/proc/cpuinfo, else platform.processor()), logical CPUs, memory (GiB,
    /proc/meminfo), OS and Python."""
    model = ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    mem = round(int(line.split()[1]) / 2**20, 1)
                    break
    except (OSError, ValueError, IndexError):
        pass
    return {"cpu": model or platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "memory_gib": mem,
            "system": f"{platform.system()} {platform.release()}",
            "python": platform.python_version()}


def load_now() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


class LoadSampler:
    """`with LoadSampler() as s:` samples the 1-min load average at entry, every
    `period` seconds and at exit into `s.samples`."""

    def __init__(self, period: float = 10.0):
        self.period = period
        self.samples: list[float] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _sample(self) -> None:
        v = load_now()
        if v is not None:
            self.samples.append(v)

    def _loop(self) -> None:
        while not self._stop.wait(self.period):
            self._sample()

    def __enter__(self) -> LoadSampler:
        self._sample()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self._sample()


def load_sentence(samples: list[float]) -> str:
    """'1-min load average 0.5 at the start, median 2.1 and max 3.4 over 37 samples
    every 10 s, 1.9 at the end' (empty without samples)."""
    if not samples:
        return ""
    s = sorted(samples)
    med = s[len(s) // 2] if len(s) % 2 else 0.5 * (s[len(s) // 2 - 1] + s[len(s) // 2])
    return (f"1-min load average {samples[0]:.1f} at the start, median {med:.1f} and max "
            f"{s[-1]:.1f} over {len(samples)} samples, {samples[-1]:.1f} at the end")


def machine_sentence(m: dict[str, Any]) -> str:
    mem = f", {m['memory_gib']:g} GiB" if m.get("memory_gib") else ""
    return (f"{m.get('cpu') or 'unknown CPU'}, {m.get('cpus')} logical CPUs{mem}, "
            f"{m.get('system')}, Python {m.get('python')}")
