"""Repair of short NaN gaps in joint trajectories; long gaps are an input error."""

from __future__ import annotations

import numpy as np

from .errors import InputError


def nan_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open [start, end) runs where ``mask`` (T,) is True."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def repair_gaps(joints: np.ndarray, names: list[str], fps: float, max_gap_s: float
                ) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Linearly interpolate NaN runs no longer than ``max_gap_s``; hold the edge value at the ends.

    Joints that are NaN in every frame are left NaN (they are *absent*, to be synthesized).
    Returns the repaired joints, a (T, J) mask of repaired samples and a report of each gap.
    Raises InputError for a longer gap, naming joint, frames and the remedy.
    """
    T = joints.shape[0]
    out = joints.copy()
    repaired = np.zeros(joints.shape[:2], dtype=bool)
    report: list[dict] = []
    max_gap = max(1, round(max_gap_s * fps))
    t = np.arange(T)
    for j, name in enumerate(names):
        bad = ~np.all(np.isfinite(joints[:, j]), axis=1)
        if not bad.any() or bad.all():
            continue
        for start, end in nan_runs(bad):
            if end - start > max_gap:
                raise InputError(
                    f"joint {name!r} is missing for {end - start} frames ({(end - start) / fps:.2f} s, frames "
                    f"{start}-{end - 1}); gaps up to {max_gap_s:.2f} s are interpolated. Trim the sequence "
                    f"or fill the gap (or raise max_gap_s in the config)")
            report.append({"joint": name, "start": start, "end": end})
        good = ~bad
        for k in range(joints.shape[2]):  # 3-D joints, or 2-D image keypoints
            out[bad, j, k] = np.interp(t[bad], t[good], joints[good, j, k])
        repaired[bad, j] = True
    return out, repaired, report
