"""Contact-timing refinement: move stance boundaries where the dynamics demand it, re-solve.

Each round offers the dynamics every swing frame next to a stance (where the kinematic point is
near the floor) and re-solves with them allowed to carry force; an offered frame joins the stance
when its point then carries more than ``timing_demand_bw`` and the kinematic COM itself asks for that
much support there (m (c''_k - g) . n, :meth:`Reference.support_demand_bw`): the smoothness priors
(force rate, COM jerk) load any offered frame a little, a true flight frame included, but only a
frame the body is pushed in has the COM accelerate against gravity. A stance edge frame whose point
and inner neighbour carry less than ``timing_release_bw`` leaves it.
A boundary moves by at most one frame from where the classifier put it (its timing is good to a
frame or two; this is local repair, not a detector). The same compiled problem re-solves from the
previous solution; the round's moves are kept only when that final re-solve succeeds. (An SQP re-solve
with OSQP for its QPs, CasADi's ``sqpmethod`` on the same exact derivatives with the Hessian regularized, warm
from the solution and its multipliers, was measured instead on rajagopal_walk with its touch-downs offered: 8
SQP iterations took 1.4 s and had not converged, the dual infeasibility falling 0.65 -> 0.04 with OSQP at
1e-5, 20 iterations 5.2 s at 1e-7; IPOPT's warm re-solve took 12 iterations, 0.3 s, as many as from cold, and
with its warm-start options (warm_start_init_point, mu_init 1e-4 to 1e-6, bound pushes 1e-3 to 1e-9) 11-136.)

Status: off by default (``timing_rounds = 0``). On exact motion it restores a late touch-down and
leaves correct boundaries alone (tests/test_dynamics.py). On the 32 force-plate files (clean and noisy,
3 rounds) it lowered the noisy total vertical GRF RMSE from 28.3 to 27.6 % body weight but not the
per-foot one (24.4 -> 24.5) and raised the dynamics skate from 0.40 to 0.99 % (8.3 % on one drop jump):
the second difference of an estimated COM is too noisy for the demand test, which noise alone passes.
"""

from __future__ import annotations

import logging

import numpy as np

from ..gaps import nan_runs
from ..skeletons import CONTACT_POINTS
from .config import DynamicsConfig
from .problem import Problem, Solution

log = logging.getLogger(__name__)
MIN_STANCE_FRAMES = 2


def _run_lengths(c: np.ndarray) -> np.ndarray:
    """(T, 4) length of the stance run each stance frame belongs to (0 in swing)."""
    out = np.zeros(c.shape, int)
    for i in range(c.shape[1]):
        for s, e in nan_runs(c[:, i]):
            out[s:e, i] = e - s
    return out


def _edges(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(outside, inside) masks: swing frames next to a stance, and stance frames next to a swing."""
    pad = np.pad(c, ((1, 1), (0, 0)))
    return ~c & (pad[:-2] | pad[2:]), c & ~(pad[:-2] & pad[2:])


def _releases(sol: Solution, config: DynamicsConfig) -> np.ndarray:
    """Stance edge frames carrying (with their inner neighbour) less than ``timing_release_bw``."""
    c, fn = sol.contacts, sol.forces_bw[..., 2]
    _, inside = _edges(c)
    light = fn < config.timing_release_bw
    swing = np.pad(~c, ((1, 1), (0, 0)), constant_values=True)  # before the first frame / after the last
    lit = np.pad(light, ((1, 1), (0, 0)))
    first = inside & swing[:-2]  # swing before: a stance start, whose inner neighbour is t+1
    last = inside & swing[2:]
    out = light & ((first & lit[2:]) | (last & lit[:-2]))
    return out & (_run_lengths(c) > MIN_STANCE_FRAMES)


def refine_timing(problem: Problem, sol: Solution, config: DynamicsConfig) -> tuple[Solution, list[dict]]:
    """Up to ``timing_rounds`` rounds of moves and warm re-solves; returns the last successful
    solution and the moves made (frame, point, 'grow'/'release', round). ``problem`` must be built for
    any schedule (``Problem(ref, config)``): each round solves new ones."""
    moves: list[dict] = []
    c0 = sol.contacts
    may_grow, may_release = _edges(c0)
    ref = problem.ref
    may_grow &= ref.floor.clearance(ref.points) < config.contact_height_m
    moved = np.zeros_like(c0)
    demanded = ref.support_demand_bw() > config.timing_demand_bw
    for k in range(config.timing_rounds):
        offer = may_grow & ~moved & ~sol.contacts
        trial = problem.solve(sol.contacts | offer, warm=sol) if offer.any() else sol
        if not trial.success:
            break
        grow = offer & (trial.forces_bw[..., 2] > config.timing_demand_bw) & demanded[:, None]
        release = _releases(sol, config) & may_release & ~moved
        if not (grow.any() or release.any()):
            break
        new = problem.solve((sol.contacts | grow) & ~release, warm=trial)
        if not new.success:
            log.warning("timing round %d: re-solve failed (%s); keeping the previous schedule", k + 1,
                        new.report["status"])
            break
        moved |= grow | release
        for kind, mask in (("grow", grow), ("release", release)):
            moves += [{"frame": int(t), "point": CONTACT_POINTS[i], "move": kind, "round": k + 1}
                      for t, i in zip(*np.nonzero(mask), strict=True)]
        log.info("timing round %d: %d frames joined a stance, %d left one; objective %.4g -> %.4g", k + 1,
                 int(grow.sum()), int(release.sum()), sol.report["objective"], new.report["objective"])
        sol = new
    return sol, moves
