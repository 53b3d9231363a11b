"""numba, when installed: the project's compile options, an on-disk cache that never goes stale,
and a fork-safe threading layer.

- ``njit``: ``numba.njit(cache=..., nogil=True)``; without numba (or with
  ``SOFTLAND_DISABLE_NUMBA=1``) the identity, so the same source runs as plain Python.
- The cache: numba checks only the decorated function's own file (its mtime and size), not its
  callees in other modules nor module-level constants such as the settings slots of
  :mod:`softland_env.params`, so an edit there used to be served stale code. Here the cache folder
  is keyed by a hash of every source file of ``softland_env`` (plus the decorated function's own
  file and numba's version): any edit gives a fresh folder. Root: ``$SOFTLAND_CACHE_DIR``, else
  ``$XDG_CACHE_HOME/softland/numba``, else ``~/.cache/softland/numba``; ``SOFTLAND_NUMBA_CACHE=0``
  turns caching off; an unwritable root does too.
- Threads: the threaded kernel uses numba's ``workqueue`` layer unless ``NUMBA_THREADING_LAYER`` is
  set. GNU OpenMP (numba's default pick where installed) kills a child forked from a process that
  used it ("fork() called from a process already using GNU OpenMP"); workqueue survives a fork.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

_PACKAGE_DIR = Path(__file__).resolve().parent

try:  # numba is an optional accelerator: the same source runs as plain Python without it.
    if os.environ.get("SOFTLAND_DISABLE_NUMBA", "") not in ("", "0"):
        raise ImportError("disabled by SOFTLAND_DISABLE_NUMBA")
    import numba
    from numba import njit as _numba_njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised in a subprocess test
    numba = None  # type: ignore[assignment]
    HAVE_NUMBA = False

#: The threading layer the threaded kernel runs on (see the module docstring).
THREADING_LAYER = os.environ.get("NUMBA_THREADING_LAYER", "workqueue")
if HAVE_NUMBA and "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = THREADING_LAYER  # type: ignore[attr-defined]


@cache
def _package_hash() -> str:
    digest = hashlib.sha256(numba.__version__.encode() if HAVE_NUMBA else b"")
    for path in sorted(_PACKAGE_DIR.rglob("*.py")):  # the families' subpackages too
        digest.update(str(path.relative_to(_PACKAGE_DIR)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_root() -> Path | None:
    """The folder numba caches compiled kernels in, or None when caching is off."""
    if os.environ.get("SOFTLAND_NUMBA_CACHE", "1") in ("0", "", "false", "no"):
        return None
    root = os.environ.get("SOFTLAND_CACHE_DIR")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "softland" / "numba"


@cache
def _cache_dir(source_file: str) -> str | None:
    root = cache_root()
    if root is None:
        return None
    digest = hashlib.sha256(_package_hash().encode())
    path = Path(source_file)
    if path.parent != _PACKAGE_DIR and path.is_file():
        digest.update(path.read_bytes())
    folder = root / digest.hexdigest()[:20]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")  # also marks the folder as recently used
        probe.unlink()
    except OSError:
        return None
    _prune(root, keep=KEEP_CACHE_FOLDERS)
    return str(folder)


#: Cache folders kept (each edit of the sources makes a new one, ~0.5 MB): the most recently used.
KEEP_CACHE_FOLDERS = 8


def _prune(root: Path, keep: int) -> None:
    import shutil

    try:
        folders = sorted(
            (p for p in root.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True
        )
    except OSError:
        return
    for old in folders[keep:]:
        shutil.rmtree(old, ignore_errors=True)


def _compile(func: Callable[..., Any], **options: Any) -> Any:
    source = getattr(func, "__code__", None)
    folder = _cache_dir(source.co_filename) if source is not None else None
    if folder is None:
        return _numba_njit(cache=False, **options)(func)
    # numba fixes a function's cache folder when it is decorated, from config.CACHE_DIR.
    config: Any = numba.config  # its settings are module attributes made at run time
    saved = config.CACHE_DIR
    config.CACHE_DIR = folder
    try:
        return _numba_njit(cache=True, **options)(func)
    finally:
        config.CACHE_DIR = saved


def njit(func: Callable[..., Any]) -> Any:
    """Compile ``func`` with the project's options (cached); plain Python without numba."""
    if not HAVE_NUMBA:
        return func
    return _compile(func, nogil=True)


def njit_inline(func: Callable[..., Any]) -> Any:
    """As :func:`njit`, inlined by numba into its callers: for small helpers that take arrays,
    whose call (each array passed as its ~7 exploded fields) would cost ~20 ns per row."""
    if not HAVE_NUMBA:
        return func
    return _compile(func, nogil=True, inline="always")


def njit_parallel(func: Callable[..., Any]) -> Any:
    """As :func:`njit`, with ``parallel=True`` (``prange`` loops over numba's threads)."""
    if not HAVE_NUMBA:
        return func
    return _compile(func, nogil=True, parallel=True)


__all__ = ["HAVE_NUMBA", "THREADING_LAYER", "cache_root", "njit", "njit_inline", "njit_parallel"]
