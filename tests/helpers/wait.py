"""Waiting for a condition, with a bound: the tests' and the benches' one wait loop."""

from __future__ import annotations

import time


def until(fn, what: str, timeout: float = 60.0, interval: float = 0.05,
          error: type[BaseException] = AssertionError):
    """`fn()`'s first truthy value, asked every `interval` s; `error("timed out waiting
    for <what>")` after `timeout` s (a bench passes SystemExit: a message, no trace)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = fn()
        if v:
            return v
        time.sleep(interval)
    raise error(f"timed out waiting for {what}")
