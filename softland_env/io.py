"""Output files, written all or nothing: the one atomic writer of the project.

Every result file (the harness's CSV and JSON, the leaderboard, the reproduction report, the
figures) goes through :func:`atomic_write`: the content is written to a temporary file in the
destination folder and renamed over the destination (``os.replace``, atomic on POSIX), so a crash
or Ctrl-C mid-write leaves the previous file intact. The file gets the modes of a plain ``open``
(``0o666`` less the umask), not the ``0o600`` of :func:`tempfile.mkstemp`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "atomic_write",
    "default_file_mode",
    "save_figure",
    "strict_json",
    "write_json",
    "write_text",
]


def _umask() -> int:
    try:  # Linux: read it without changing it (os.umask sets it, racing other threads)
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def default_file_mode() -> int:
    """``0o666 & ~umask``: the mode ``open(path, "w")`` gives a new file."""
    return 0o666 & ~_umask()


def _temporary(path: Path, suffix: str = "") -> str:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    return tmp


def _commit(tmp: str, path: Path) -> None:
    os.chmod(tmp, default_file_mode())
    os.replace(tmp, path)


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None], mode: str = "w") -> Path:
    """Write ``path`` all or nothing: ``write(f)`` fills a temporary file, renamed into place.

    ``mode`` is ``"w"`` (text, UTF-8, newlines as written) or ``"wb"``. The parent folder is
    created; the file ends with mode ``0o666 & ~umask``. Returns the path.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path)
    try:
        if "b" in mode:
            with open(tmp, mode) as f:
                write(f)
        else:
            with open(tmp, mode, encoding="utf-8", newline="") as f:
                write(f)
        _commit(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_text(path: str | os.PathLike, text: str) -> Path:
    """:func:`atomic_write` of a string."""
    return atomic_write(path, lambda f: f.write(text))


def strict_json(obj: Any) -> Any:
    """``obj`` with NaN and infinities as None (JSON null), through dicts, lists and tuples:
    ``json`` would otherwise write ``NaN``, which strict JSON parsers reject."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    return obj


def write_json(path: str | os.PathLike, obj: Any, **dump_kwargs: Any) -> Path:
    """:func:`atomic_write` of ``json.dump(obj, f, **dump_kwargs)``."""
    return atomic_write(path, lambda f: json.dump(obj, f, **dump_kwargs))


#: Significant digits of a stored mean (Monte Carlo means of 10^3 episodes carry 3 or 4) and
#: decimals of a stored probability (rates of 10^3 episodes are exact at 3).
MEAN_DIGITS = 5
PROBABILITY_DECIMALS = 4


def stored_figure(key: str, value: float) -> float:
    """``value`` at the precision it carries: a probability (a key ``p_*``, its interval
    ``p_*_ci95``) to :data:`PROBABILITY_DECIMALS` decimals, anything else to
    :data:`MEAN_DIGITS` significant digits; NaN and infinities as they are."""
    if not math.isfinite(value) or value == 0.0:
        return value
    if key.startswith("p_"):
        return round(value, PROBABILITY_DECIMALS)
    return float(f"{value:.{MEAN_DIGITS}g}")


def stored_figures(obj: Any, key: str = "") -> Any:
    """A copy of a summary (nested dicts and lists of figures) with every float at its stored
    precision (:func:`stored_figure`, by the key it is found under); integers, flags and strings
    as they are. Files written this way are the same on any machine whose last bits differ."""
    if isinstance(obj, dict):
        return {
            k: stored_figures(v, str(k) if not key.startswith("p_") else key)
            for k, v in obj.items()
        }
    if isinstance(obj, (list, tuple)):
        return [stored_figures(v, key) for v in obj]
    if isinstance(obj, bool) or not isinstance(obj, float):
        return obj
    return stored_figure(key, obj)


#: Metadata matplotlib would write (its version; a date in PDF and SVG), left out so a rerun
#: elsewhere writes the same bytes.
_NO_METADATA = {
    ".png": {"Software": None},
    ".pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    ".svg": {"Creator": None, "Date": None},
}


def save_figure(fig: Any, path: str | os.PathLike, **savefig_kwargs: Any) -> Path:
    """Save a matplotlib figure all or nothing (the format is taken from ``path``'s suffix),
    without a timestamp or a version in its metadata."""
    path = Path(path)
    savefig_kwargs.setdefault("metadata", _NO_METADATA.get(path.suffix.lower(), {}))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path, suffix=path.suffix)
    try:
        fig.savefig(tmp, **savefig_kwargs)
        _commit(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
