"""What a format reader returns, and the registry that picks a reader by file extension."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError


@dataclass
class RawPose:
    """Joint positions as stored in a file, before units, axes and names are made canonical.

    joints : (T, K, 3) in the file's units and axes; NaN where a joint is missing in a frame.
    names : K joint names as the file has them (canonical, a preset's, or aliases), or None when
        the file has no names (then ``--skeleton`` gives the order).
    fps, units ('m', 'cm', 'mm', 'inch'), up ('+x' .. '-z'): what the file *says*; None = unknown,
        to be inferred by the loader.
    confidence : (T, K) in [0, 1] or None.
    extras : auxiliary per-frame arrays passed through to Motion.extras (image keypoints ...).
    meta : provenance for Motion.source (format, marker rules, notes).
    """

    joints: np.ndarray
    names: list[str] | None
    fps: float | None = None
    units: str | None = None
    up: str | None = None
    confidence: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


Reader = Callable[[Path], RawPose]
READERS: dict[str, Reader] = {}


def fps_from_time(time: np.ndarray, meta: dict[str, Any]) -> float | None:
    """Frame rate of a time column (s): frames over the whole span, (n - 1) / (t_last - t_first), which a
    column's rounding barely moves (60 fps written to 6 decimals reads 60.0000; 1 / its median step read 59.9988).
    None when it does not sample uniformly (every step within 0.1 % of the median, 1 us for rounding); then
    ``meta["fps_unknown"]`` says so, for the loader's error."""
    t = np.asarray(time, dtype=np.float64).ravel()
    dt = np.diff(t)
    if len(dt) and np.all(dt > 0) and np.ptp(dt) < 1e-3 * np.median(dt) + 1e-6:
        return float(len(dt) / (t[-1] - t[0]))
    if len(dt):
        meta["fps_unknown"] = (f"its time column does not step uniformly (steps {1000 * np.nanmin(dt):.4g} to "
                               f"{1000 * np.nanmax(dt):.4g} ms)")
    return None


def reader(*extensions: str) -> Callable[[Reader], Reader]:
    """Register a function ``read(path) -> RawPose`` for the given extensions (with the dot)."""

    def register(fn: Reader) -> Reader:
        for ext in extensions:
            READERS[ext.lower()] = fn
        return fn

    return register


def read_raw(path: str | Path) -> RawPose:
    """Read ``path`` with the reader registered for its extension."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    fn = READERS.get(path.suffix.lower())
    if fn is None:
        raise InputError(f"{path}: unsupported file type {path.suffix!r}; "
                         f"supported: {', '.join(sorted(READERS))}")
    try:
        return fn(path)
    except InputError:
        raise
    except Exception as exc:  # a reader met a file it cannot parse: report it as bad input
        raise InputError(f"{path}: could not read as {path.suffix} ({type(exc).__name__}: {exc})") from exc
