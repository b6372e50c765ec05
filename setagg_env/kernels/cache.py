"""numba's on-disk cache, keyed by every source file the compiled kernels are built from.

numba keys a cached function by its own source file only: a kernel in ``rk4.py`` that calls or
inlines :func:`setagg_env.model.dynamics.arm_qdd_cs` keeps its cached machine code when only
``dynamics.py`` changes (numba's docs, "Cache invalidation": changes in called functions are
not detected). :func:`njit` is ``numba.njit`` with the cache placed in a directory named by the
digest of :data:`SOURCES`, so an edit to any of them recompiles every kernel once.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

PACKAGE = Path(__file__).resolve().parents[1]

# every file whose code (functions, inlined helpers, frozen module constants) ends up in a
# cached kernel; tests/test_kernels_cache.py checks that each compiled function's file is here
SOURCES = (
    "kernels/rk4.py",
    "kernels/env_step.py",
    "envs/safety.py",
    "model/dynamics.py",
    "model/control.py",
    "sets/kernels.py",
)


@functools.cache
def digest() -> str:
    """SHA-256 (16 hex digits) over the paths and bytes of :data:`SOURCES`."""
    h = hashlib.sha256()
    for rel in SOURCES:
        h.update(rel.encode() + b"\0" + (PACKAGE / rel).read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=d).close()
    except OSError:
        return False
    return True


@functools.cache
def cache_dir() -> str | None:
    """``numba-<digest>`` under ``$NUMBA_CACHE_DIR/setagg`` when that is set, else under the
    package's ``__pycache__`` (older digests there are removed: they belong to this checkout),
    else under ``$XDG_CACHE_HOME/setagg`` (``~/.cache``); ``None`` where none is writable
    (numba's own per-file locators then apply)."""
    import numba

    name = f"numba-{digest()}"
    if numba.config.CACHE_DIR:
        d = Path(numba.config.CACHE_DIR) / "setagg" / name
        if _writable(d):
            return str(d)
    tree = PACKAGE / "__pycache__"
    d = tree / name
    fresh = not d.exists()
    if _writable(d):
        if fresh:
            for old in tree.glob("numba-*"):
                if old.name != name:
                    shutil.rmtree(old, ignore_errors=True)
        return str(d)
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    d = home / "setagg" / name
    return str(d) if _writable(d) else None


def njit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)``; with ``cache=True`` the cache lives in :func:`cache_dir`.

    numba resolves a dispatcher's cache directory when it is created, from
    ``numba.config.CACHE_DIR``; that setting is changed for the decoration only."""
    import numba

    def deco(fn: Callable[..., Any]) -> Any:
        d = cache_dir() if options.get("cache") else None
        if d is None:
            return numba.njit(**options)(fn)
        old = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = d
        try:
            return numba.njit(**options)(fn)
        finally:
            numba.config.CACHE_DIR = old

    return deco
