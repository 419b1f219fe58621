"""CSV: one row per frame, columns ``<name>_x, <name>_y, <name>_z`` (optional ``frame``, ``time``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..errors import InputError
from .base import RawPose, fps_from_time, reader


@reader(".csv")
def read_csv(path: Path) -> RawPose:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if len(rows) < 2:
        raise InputError(f"{path}: needs a header row and at least one data row")
    header = [h.strip() for h in rows[0]]
    names: list[str] = []
    cols: list[tuple[int, int, int]] = []
    for i, h in enumerate(header):
        if h.lower().endswith("_x"):
            base = h[:-2]
            try:
                cols.append((i, header.index(base + "_y"), header.index(base + "_z")))
            except ValueError:
                raise InputError(f"{path}: column {h!r} has no matching {base}_y / {base}_z") from None
            names.append(base)
    if not names:
        raise InputError(f"{path}: no '<joint>_x, <joint>_y, <joint>_z' columns in the header")
    try:
        values = np.array([[float(v) if v.strip() else np.nan for v in r] for r in rows[1:] if r], dtype=float)
    except ValueError as exc:
        raise InputError(f"{path}: non-numeric value ({exc})") from None
    if values.ndim != 2 or values.shape[1] != len(header):
        raise InputError(f"{path}: rows have a different number of columns than the header")
    joints = np.stack([values[:, list(c)] for c in cols], axis=1)
    lower = [h.lower() for h in header]
    meta = {"format": "csv"}
    fps = fps_from_time(values[:, lower.index("time")], meta) if "time" in lower else None
    return RawPose(joints, names, fps, meta=meta)
