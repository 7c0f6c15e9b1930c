"""The compiled kernels (numba), or the same code run by Python until they are ready.

Every numba kernel of the library (fields/_distance_kernel, _fmm_kernel, _fmm_finish,
_max_kernel, _heap; vehicle/_kernel; world/_clearance_kernel; planners/_dc_kernel) is
looked up through `module(name)`: the compiled module once compiled kernels may be used,
otherwise a copy of the same module loaded with numba's JIT off, whose functions are the
very Python functions numba would compile (no fastmath anywhere: the same IEEE arithmetic
in the same order, so the same fields, poses and decisions to the bit, only slower).
The MPC's own search (planners/_kernel) has its numpy reference, `use_compiled()` picks.

Modes (`set_mode`, or the environment variable AUV_KERNELS, read by every process):

- "compiled" (the library's default): compiled kernels, compiled on first use (numba
  caches them on disk, `cache=True`).
- "reference": never the compiled kernels (no compile at all).
- "when-ready": the reference until the kernels are ready, then the compiled ones, group
  by group (`GROUPS`, in the order they are compiled): ready means `python -m
  planner.sim.warm` (`compile_all`) has compiled the group into numba's cache and written
  its stamp (`stamp_path(group)`, named after the kernels' source, numba and Python, in
  that cache), or, in a process that loads them itself (`own_loading`: the server), that
  it has loaded them (`mark_ready`). `auv-sandbox serve` and `auv-sandbox api` start in
  this mode and run that compile in a child process (server/warmup.py), so nothing waits
  for a compile: a fresh machine answers at once and plans on the reference.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
import sys
import threading
import time
from importlib.util import find_spec
from pathlib import Path
from types import ModuleType

GROUPS = {  # compiled and made ready together, in this order (the slowest reference first)
    "arrival": ("planner.fields._heap", "planner.fields._fmm_kernel",
                "planner.fields._fmm_finish"),
    "barrier": ("planner.fields._distance_kernel", "planner.fields._max_kernel"),
    "search": ("planner.planners._kernel",),
    "vehicle": ("planner.vehicle._kernel",),
    "clearance": ("planner.world._clearance_kernel",),
    "dc": ("planner.planners._dc_kernel",),
}
KERNELS = tuple(m for mods in GROUPS.values() for m in mods)
GROUP_OF = {m: g for g, mods in GROUPS.items() for m in mods}
MODES = ("compiled", "reference", "when-ready")
RECHECK_S = 1.0  # a process waiting for the kernels looks for their stamps this often

_lock = threading.RLock()
_mode: str | None = None
_ready: set[str] = set()  # groups known ready (when-ready mode)
_checked: dict[str, float] = {}
_loader = False  # this process loads groups itself (`mark_ready`) instead of by stamp
_reference: dict[str, ModuleType] = {}
_compiled: dict[str, ModuleType] = {}  # kernel modules imported whole (`module`)


def mode() -> str:
    global _mode
    if _mode is None:  # read once; set_mode changes it
        m = os.environ.get("AUV_KERNELS", "compiled")
        _mode = m if m in MODES else "compiled"
    return _mode


def set_mode(m: str) -> None:
    """Set this process's mode and its children's (through AUV_KERNELS)."""
    global _mode, _loader
    if m not in MODES:
        raise ValueError(f"kernels: mode must be one of {', '.join(MODES)}")
    with _lock:
        _mode, _loader = m, False
        _ready.clear()
        _checked.clear()
        os.environ["AUV_KERNELS"] = m


@functools.cache
def available() -> bool:
    """Whether numba is installed at all (without it the library's own fallbacks run)."""
    return find_spec("numba") is not None


def source_digest() -> str:
    """What the compiled code depends on: the kernels' source, numba's and Python's
    versions (a change of any of them needs a new compile)."""
    h = hashlib.sha256()
    for name in KERNELS:
        spec = find_spec(name)
        if spec is not None and spec.origin:
            h.update(Path(spec.origin).read_bytes())
    try:
        from importlib.metadata import version

        h.update(version("numba").encode())
    except Exception:
        pass
    h.update(sys.version.encode())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where numba caches compiled kernels: NUMBA_CACHE_DIR, else beside the sources
    (planner/**/__pycache__)."""
    d = os.environ.get("NUMBA_CACHE_DIR")
    return Path(d) if d else Path(__file__).resolve().parent / "__pycache__"


def stamp_path(group: str) -> Path:
    """The file `compile_all` writes once `group` is in numba's cache."""
    return cache_dir() / f"auv-sandbox-kernels-{source_digest()}-{group}.ready"


_here = threading.local()


def ready(group: str = "search") -> bool:
    """Whether `group`'s compiled kernels may be used now (see the modes)."""
    m = _mode or mode()
    if m == "compiled":  # the library's default: the fast path of every kernel call
        return available()
    if getattr(_here, "forced", None) == group:
        return True
    if m == "reference" or not available():
        return False
    if group in _ready:
        return True
    if _loader:  # this process loads them itself before it uses them
        return False
    now = time.monotonic()
    if now - _checked.get(group, -1e9) >= RECHECK_S:
        _checked[group] = now
        try:
            if stamp_path(group).exists():
                _ready.add(group)
        except OSError:
            pass
    return group in _ready


def mark_ready(group: str) -> None:
    """This process has loaded `group`'s compiled kernels (a loader thread did)."""
    _ready.add(group)


def own_loading() -> None:
    """From now on this process makes groups ready itself (`mark_ready`), after loading
    them, instead of on their stamps (so no run pays the load from the cache)."""
    global _loader
    _loader = True


class forced:
    """`with forced(group):` this thread uses `group`'s compiled kernels (compiling or
    loading them), whatever the mode; the other threads are not affected."""

    def __init__(self, group: str):
        self.group = group

    def __enter__(self) -> None:
        self._before = getattr(_here, "forced", None)
        _here.forced = self.group

    def __exit__(self, *exc: object) -> None:
        _here.forced = self._before


def ready_groups() -> list[str]:
    return [g for g in GROUPS if ready(g)]


def use_compiled(wanted: bool = True, group: str = "search") -> bool:
    """`wanted` (a planner's `kernel == "numba"`) and `group` is ready."""
    return wanted and ready(group)


def module(name: str) -> ModuleType:
    """The kernel module `name`: compiled when its group is ready, else its Python
    copy."""
    if (_mode == "compiled" and available()) or ready(GROUP_OF[name]):
        mod = _compiled.get(name)  # not sys.modules: another thread may be importing it
        if mod is None:  # (a partly initialised module there, without its functions yet)
            with _lock:  # never while a reference copy is being loaded
                mod = _compiled[name] = importlib.import_module(name)
        return mod
    return reference(name)


def reference(name: str) -> ModuleType:
    """A copy of kernel module `name` loaded with numba's JIT off (its functions plain
    Python, the kernel modules it imports too), kept apart from the compiled modules:
    sys.modules and the packages' attributes are put back as they were."""
    mod = _reference.get(name)
    if mod is not None:
        return mod
    import numba

    with _lock:
        if name in _reference:
            return _reference[name]
        saved = {k: sys.modules.get(k) for k in KERNELS}
        parents = {}
        for k in KERNELS:
            pkg, _, leaf = k.rpartition(".")
            if pkg in sys.modules and hasattr(sys.modules[pkg], leaf):
                parents[k] = getattr(sys.modules[pkg], leaf)
        jit = numba.config.DISABLE_JIT
        try:
            numba.config.DISABLE_JIT = True
            for k in KERNELS:
                sys.modules.pop(k, None)
            importlib.import_module(name)
            for k in KERNELS:  # the kernel modules loaded with it (the heap) are copies too
                if sys.modules.get(k) is not None and k not in _reference:
                    _reference[k] = sys.modules[k]
        finally:
            numba.config.DISABLE_JIT = jit
            for k in KERNELS:
                if saved[k] is not None:
                    sys.modules[k] = saved[k]
                else:
                    sys.modules.pop(k, None)
                pkg, _, leaf = k.rpartition(".")
                if pkg in sys.modules:
                    if k in parents:
                        setattr(sys.modules[pkg], leaf, parents[k])
                    elif hasattr(sys.modules[pkg], leaf):
                        delattr(sys.modules[pkg], leaf)
        return _reference[name]
