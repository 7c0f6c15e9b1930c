"""The server's cold start: the compile child runs while the server answers, is reaped
when it ends, and each group it compiles is loaded before runs use it."""

from __future__ import annotations

import os
import sys
import threading

import numba  # noqa: F401  (numba fixes its cache folder at import: the NUMBA_CACHE_DIR
import pytest  # set below only moves the stamps, never numba's compiled kernels)

from planner import kernels
from server.warmup import Warmup


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # where the stamps are looked for
    before = kernels.mode()
    yield tmp_path
    kernels.set_mode(before)


def _child(groups, code=0):
    """A stand-in for `python -m planner.sim.warm` that writes the stamps of `groups`
    once told to (a file appears), then exits with `code`."""
    paths = [str(kernels.stamp_path(g)) for g in groups]
    go = str(kernels.cache_dir() / "go")
    script = ("import os, sys, time\n"
              f"while not os.path.exists({go!r}): time.sleep(0.01)\n"
              f"for p in {paths!r}: open(p, 'w').write('x')\n"
              f"sys.exit({code})\n")
    return [sys.executable, "-c", script], go


def _until(cond, timeout=60.0):
    ev = threading.Event()
    while not cond():
        assert not ev.wait(0.02) and (timeout := timeout - 0.02) > 0, "never came true"


def test_runs_use_the_reference_until_each_group_is_loaded(cache):
    cmd, go = _child(kernels.GROUPS)
    w = Warmup(cmd).start()
    try:
        assert kernels.mode() == "when-ready" and os.environ["AUV_KERNELS"] == "when-ready"
        assert w.status()["compiling"] and kernels.ready_groups() == []
        assert "reference code" in w.text()
        open(go, "w").close()  # the child "compiles"
        _until(lambda: w.done)
        assert kernels.ready_groups() == list(kernels.GROUPS)
        assert w.text() is None and w.status()["pending"] == []
        _until(lambda: w.returncode is not None)
        assert w.returncode == 0
        with pytest.raises(ChildProcessError):  # reaped: no <defunct> child left
            os.waitpid(w.proc.pid, os.WNOHANG)
    finally:
        w.stop()


def test_a_warm_cache_starts_no_child(cache):
    for g in kernels.GROUPS:
        kernels.stamp_path(g).write_text("x")
    w = Warmup(["false"]).start()
    try:
        assert w.proc is None
        _until(lambda: w.done)
    finally:
        w.stop()


def test_a_failed_compile_is_said_and_the_reference_goes_on(cache):
    cmd, go = _child(["arrival"], code=3)
    w = Warmup(cmd).start()
    try:
        open(go, "w").close()
        _until(lambda: w.returncode is not None and not w._threads[-1].is_alive())
        assert w.returncode == 3 and "failed (exit 3" in w.error
        assert kernels.ready_groups() == ["arrival"]  # what it did compile is used
        assert "failed" in w.text()
    finally:
        w.stop()
