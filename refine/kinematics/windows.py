"""Long inputs: the kinematic fit in overlapping windows (:mod:`refine.windowing`).

One Levenberg-Marquardt system holds J'J, its damped factor and the isotropic Gram band, about 90 kB per
frame: 5.4 GB for 10 minutes at 100 fps. Fitted window by window, memory is that of one window. Window
k+1 holds its first two frames at window k's solution, so the second differences and planted steps that
cross the seam are those of one motion; and it starts from window k's solution where they overlap.
"""

from __future__ import annotations

import logging

import numpy as np

from ..windowing import SEAM_FRAMES, layout
from .skeleton import Skeleton
from .solve import Terms, levenberg_marquardt

log = logging.getLogger(__name__)


def solve_windows(skel: Skeleton, q0: np.ndarray, terms: Terms, mu0: float | None = None) -> tuple[np.ndarray, dict]:
    """:func:`levenberg_marquardt` over the whole sequence, in windows of ``terms.config.window_s`` when longer;
    the report sums iterations, cost and sizes over the windows and keeps the first status that is not
    "converged". ``mu0``: the damping to start from (a single window's report gives it back as "mu"; windows
    start from the default)."""
    W, starts = layout(len(q0), terms.fps, terms.config.window_s, terms.config.overlap_s)
    if len(starts) == 1:
        return levenberg_marquardt(skel, q0, terms, mu0)
    q = q0.copy()
    reports = []
    for k, s in enumerate(starts):
        q[s: s + W], rep = levenberg_marquardt(skel, q[s: s + W], terms.window(s, s + W, SEAM_FRAMES if k else 0))
        log.debug("kinematic window %d/%d (frames %d-%d): %s after %d iterations", k + 1, len(starts), s, s + W,
                  rep["status"], rep["iterations"])
        reports.append(rep)
    unconverged = [r["status"] for r in reports if r["status"] != "converged"]
    report = {name: sum(r[name] for r in reports) for name in ("iterations", "cost", "variables", "residuals")}
    return q, {**report, "status": unconverged[0] if unconverged else "converged", "windows": len(starts),
               "window_frames": W, "iterations_per_window": [r["iterations"] for r in reports]}
