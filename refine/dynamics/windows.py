"""Long inputs: the trajectory optimization in overlapping windows (:mod:`refine.windowing`), one compiled
problem for all.

Window k+1 holds its first two frames at window k's solution (the seam), so every dynamics row across the
seam is one that window k satisfied: m c'' = sum f + m g holds at every frame of the stitched result. All
windows have the same length, so one problem is built and re-solved with each window's reference.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..windowing import SEAM_FRAMES, layout
from .config import DynamicsConfig
from .problem import Problem, Solution
from .reference import Reference
from .variables import N_Z

log = logging.getLogger(__name__)


def solve_windows(ref: Reference, config: DynamicsConfig) -> tuple[Solution, Problem]:
    """The whole sequence's solution, stitched from its windows, and the (last window's) problem.

    A window that fails ends the loop: its solution (with IPOPT's status) is returned as is."""
    T = ref.n_frames
    W, starts = layout(T, ref.fps, config.window_s, config.overlap_s)
    if len(starts) == 1:  # built for its schedule, unless the timing loop will re-solve others
        problem = Problem(ref, config, schedule=None if config.timing_rounds else ref.contacts)
        return problem.solve(ref.contacts), problem
    problem = Problem(ref.window(0, W), config)  # one problem for every window's schedule
    t0 = time.perf_counter()
    pieces: list[tuple[int, Solution]] = []
    for k, s in enumerate(starts):
        head = None
        if pieces:
            s_prev, prev = pieces[-1]
            head = prev.x.reshape(W, N_Z)[s - s_prev:s - s_prev + SEAM_FRAMES]
        window = ref.window(s, s + W)
        sol = problem.solve(window.contacts, ref=window, head=head)
        log.debug("dynamics window %d/%d (frames %d-%d): %s", k + 1, len(starts), s, s + W, sol.report["status"])
        if not sol.success:
            sol.report["window"] = f"{k + 1} of {len(starts)} (frames {s}-{s + W})"
            return sol, problem
        pieces.append((s, sol))
    return _stitch(pieces, T, W, time.perf_counter() - t0), problem


def _stitch(pieces: list[tuple[int, Solution]], T: int, W: int, seconds: float) -> Solution:
    """Window k's frames [s_k, s_k+1), the last window's to its end; reports summed."""
    keep = [(s, (pieces[k + 1][0] if k + 1 < len(pieces) else T) - s, sol) for k, (s, sol) in enumerate(pieces)]

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(sol, name)[:n] for _, n, sol in keep])

    x = np.concatenate([sol.x.reshape(W, N_Z)[:n] for _, n, sol in keep]).ravel()
    reports = [sol.report for _, _, sol in keep]
    costs = {name: sum(r["costs"][name] for r in reports) for name in reports[0]["costs"]}
    report = {**reports[-1], "iterations": sum(r["iterations"] for r in reports),
              "objective": sum(r["objective"] for r in reports), "seconds": seconds, "costs": costs,
              "windows": len(pieces), "window_frames": W,
              "iterations_per_window": [r["iterations"] for r in reports]}
    return Solution(cat("com"), cat("angmom"), cat("theta"), cat("forces"), cat("forces_bw"), cat("points"),
                    cat("force_points"), cat("contacts"), x, np.zeros(0), np.zeros(0), report)
