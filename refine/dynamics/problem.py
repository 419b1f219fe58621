"""The NLP: per-frame variables, constraints and costs assembled into one sparse problem, solved by
IPOPT (MUMPS, exact Hessian) through CasADi.

Each part is one small SX function of a window of frames, differentiated once on that window and
``map``-ed over the sequence (:mod:`refine.dynamics.assembly`); the reference and the schedule's
weights are parameters of the NLP. Every row couples at most four neighbouring frames, so the KKT
system is banded and one IPOPT iteration costs O(T) (about 0.13 ms per frame, half of it in MUMPS;
measured on rajagopal_walk__world, 238 frames). Building costs about 0.6 ms per frame plus 0.08 s.
A problem built for any schedule (the timing loop, windows) only takes it through bounds and
parameters; one built for a single schedule also leaves out the rows it frees (:class:`Problem`).
Only the angular dynamics ((p - c) x f), heel-toe and reach rows are nonlinear.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .assembly import Derivatives
from .config import DynamicsConfig
from .constraints import CONSTRAINTS, Constraint
from .costs import COSTS
from .reference import AXIS_K, PAD_K, POINTS_K, Reference
from .variables import bounds, pack, unpack

log = logging.getLogger(__name__)
OK_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(eq=False)
class Solution:
    """One solve: trajectories (world frame, SI), per-term costs and the solver's report."""

    com: np.ndarray  # (T, 3)
    angmom: np.ndarray  # (T, 3)
    theta: np.ndarray  # (T, 3)
    forces: np.ndarray  # (T, 4, 3) N, world
    forces_bw: np.ndarray  # (T, 4, 3) floor frame (t1, t2, n), body weights
    points: np.ndarray  # (T, 4, 3) contact points, world
    force_points: np.ndarray  # (T, 4, 3) where each point's force acts, world: the point across its sole, a toe's
    # also along its pad
    contacts: np.ndarray  # (T, 4) the schedule solved for
    x: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.report.get("status") in OK_STATUSES


def bounded_rows(constraints: list[Constraint], contacts: np.ndarray) -> list[np.ndarray]:
    """Per constraint, its rows (rows x windows, column-major) with a finite bound under ``contacts``."""
    out = []
    for c in constraints:
        lb, ub = c.bounds(contacts)
        out.append((np.isfinite(lb) | np.isfinite(ub)).ravel(order="F"))
    return out


def _force_offsets(parts: dict[str, np.ndarray], params: np.ndarray) -> np.ndarray:
    """(T, 4, 3) floor frame: where each point's force acts, from the point. A toe's s d along its pad; every
    loaded point of a foot m / f_n,foot across its sole, along n x its axis (the same moment m about the axis;
    an unloaded point's force, zero, acts at the point)."""
    T = params.shape[1]
    offset = np.zeros((T, 4, 3))
    offset[:, 1::2, :2] = parts["pad"][..., None] * params[PAD_K].T.reshape(T, 2, 2)
    axis = params[AXIS_K].T.reshape(T, 2, 2)
    normal = parts["forces_bw"][..., 2]
    foot = normal.reshape(T, 2, 2).sum(axis=2)
    across = np.divide(parts["sole"], foot, out=np.zeros((T, 2)), where=foot > 1e-9)[..., None] * np.stack(
        [-axis[..., 1], axis[..., 0]], axis=-1)
    offset[..., :2] += (normal > 1e-9)[..., None] * np.repeat(across, 2, axis=1)
    return offset


class Problem:
    """One trajectory optimization over a reference; :meth:`solve` takes the contact schedule.

    Built for any schedule (``schedule=None``), it holds every row; the schedule's bounds free the rows that do
    not apply (a swinging point's stillness). Built for one ``schedule``, it leaves those rows out: IPOPT
    carries a free row as an unbounded inequality with its slack in every KKT system, and without them one
    iteration costs about 10 % less; :meth:`solve` then takes only that schedule.
    """

    def __init__(self, ref: Reference, config: DynamicsConfig, schedule: np.ndarray | None = None):
        t0 = time.perf_counter()
        T = ref.n_frames
        self.ref, self.config, self.T = ref, config, T
        self.constraints = [make(ref, config) for make in CONSTRAINTS]
        self.costs = [make(ref, config) for make in COSTS if make.applies(config)]
        self.schedule = None if schedule is None else np.asarray(schedule, bool).copy()
        self.rows = None if schedule is None else bounded_rows(self.constraints, self.schedule)
        d = Derivatives(self.constraints, self.costs, T, self.rows)
        self._terms = ca.Function("terms", [d.x, d.p], [d.terms])
        # AMD ordering, no residual check of the KKT solves and no MUMPS scaling: the same iterates and
        # objective on six force-plate files in 16 % less solve time than the automatic ordering, the default
        # check and scaling. The kinematic start is near the solution, so the barrier starts small and falls
        # monotonically (the adaptive rule probes several mu per iteration): 13 % less on the same files,
        # objectives within 1e-4 relative. No least-squares start of the constraint multipliers (IPOPT discarded it
        # anyway: same iterates) and no nlp_grad (CasADi builds it by reverse AD of f and g, 60 ms, for lam_p, which
        # is not asked for): on the 8 forceplate + 8 noisy world files the same iterations and forces, dynamics
        # 0.355 -> 0.328 s/s. Bound multipliers start at 0.1 instead of 1: the IPOPT iterations over the 32 forceplate
        # files 520 -> 451, over the 12 mocap_clean clips 169 -> 174, forces within 0.002 % BW; dynamics pooled
        # 0.273 -> 0.255 s/s clean, 0.316 -> 0.291 noisy, 0.260 -> 0.268 mocap_clean. (mu / slack, "mu-based": 479 and
        # 197 iterations; 0.3: 475 and 165; 0.01: slower on both.) Where the Hessian of the Lagrangian is not
        # convex (the angular dynamics' (p - c) x f, weighted by its multipliers), IPOPT adds delta I and raises
        # delta 1.5-fold per failed factorization instead of 8-fold: a start far from the solution (a kick whose
        # kinematic COM swings 1 g sideways over one foot, beyond friction) then keeps its steps (bandai_kick
        # 124 -> 68 iterations, 0.37 -> 0.19 s/s; 2-fold: 95); the other 45 files of ../shared/data need no such
        # correction and solve in the same iterations to the same objectives. MUMPS's workspace is 1.5x its estimate,
        # not 11x: a workspace that large is fresh pages from the kernel at every factorization (the rajagopal walk
        # tiled to 30 s: 1.1-1.3 s of system time -> 0.2 s of 8.7 s, the same 65 iterations and objectives; on the
        # 28 forceplate and mocap_clean files the same iterations and objectives). IPOPT doubles it where MUMPS asks.
        opts = {"ipopt": {"print_level": 0, "max_iter": config.max_iterations, "tol": config.tolerance,
                          "linear_solver": "mumps", "hessian_approximation": "exact", "sb": "yes",
                          "mu_strategy": "monotone", "mu_init": 1e-3, "mumps_pivot_order": 0,
                          "mumps_scaling": 0, "mumps_permuting_scaling": 0, "fast_step_computation": "yes",
                          "constr_mult_init_max": 0.0, "bound_mult_init_val": 0.1, "perturb_inc_fact": 1.5,
                          "mumps_mem_percent": 50},
                **d.functions, "calc_lam_p": False, "no_nlp_grad": True, "print_time": False}
        self.solver = ca.nlpsol("dynamics", "ipopt", {"x": d.x, "p": d.p, "f": d.f, "g": d.g}, opts)
        self.build_seconds = time.perf_counter() - t0

    def constraint_bounds(self, contacts: np.ndarray, held: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Rows' bounds for a schedule; rows that only see the first ``held`` (fixed) frames are free."""
        lo, hi = [], []
        for k, c in enumerate(self.constraints):
            lb, ub = c.bounds(contacts)
            inside = np.asarray(c.starts(self.T)) + c.window <= held
            keep = slice(None) if self.rows is None else self.rows[k]
            lo.append(np.where(inside, -np.inf, lb).ravel(order="F")[keep])
            hi.append(np.where(inside, np.inf, ub).ravel(order="F")[keep])
        return np.concatenate(lo), np.concatenate(hi)

    def initial_guess(self, ref: Reference, contacts: np.ndarray, params: np.ndarray) -> np.ndarray:
        """The kinematic trajectories, no extra rotation, the normal force the kinematic COM's
        acceleration asks for, m (c''_k - g) . n, shared by the standing points, and each standing toe's
        force in the middle of its pad (s = 1/2: on 17 force-plate and mocap files 241 IPOPT iterations
        against 257 from s = 0, the same objectives to 1e-5)."""
        T = self.T
        need = np.clip(ref.support_demand_bw(), 0.0, self.config.max_force_bw)
        n_on = np.maximum(contacts.sum(axis=1, keepdims=True), 1)
        pts = params[POINTS_K].T.reshape(T, 4, 3)
        return pack(ref.com, ref.angmom, np.zeros((T, 3)), contacts * need[:, None] / n_on, pts,
                    0.5 * contacts[:, 1::2], np.zeros((T, 2)))

    def solve(self, contacts: np.ndarray, warm: Solution | None = None, ref: Reference | None = None,
              head: np.ndarray | None = None) -> Solution:
        """Solve for the schedule ``contacts`` (T, 4). ``warm``: a previous solution to start from;
        ``ref``: another stretch of T frames of the same sequence (default the one built for);
        ``head`` (k, N_Z): the first k frames' variables, held fixed (a window's seam)."""
        ref, T = ref or self.ref, self.T
        if self.schedule is not None and not np.array_equal(contacts, self.schedule):
            raise ValueError("this problem was built for one contact schedule and solves only that one; "
                             "build Problem(ref, config) to solve others")
        t0 = time.perf_counter()
        lbx, ubx = bounds(contacts, self.config, ref.support)
        held = 0 if head is None else len(head)
        lbx[:, :held] = ubx[:, :held] = np.asarray(head).T if held else 0.0
        lbx, ubx = lbx.ravel(order="F"), ubx.ravel(order="F")
        lbg, ubg = self.constraint_bounds(contacts, held)
        params = ref.params(contacts, self.config)
        q = params.ravel(order="F")
        x0 = self.initial_guess(ref, contacts, params) if warm is None else warm.x
        kw = {} if warm is None or warm.lam_g.size != lbg.size else {"lam_x0": warm.lam_x, "lam_g0": warm.lam_g}
        sol = self.solver(x0=np.clip(x0, lbx, ubx), p=q, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **kw)
        stats = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        parts = unpack(x, T, self.config.mu)
        frame = ref.frame
        forces = ref.weight * np.einsum("ab,tib->tia", frame, parts["forces_bw"])
        points = ref.floor.point + np.einsum("ab,tib->tia", frame, parts["points_floor"])
        force_points = points + np.einsum("ab,tib->tia", frame, _force_offsets(parts, params))
        terms = np.asarray(self._terms(x, q)).ravel()
        report = {"status": stats["return_status"], "iterations": int(stats["iter_count"]),
                  "objective": float(sol["f"]), "seconds": time.perf_counter() - t0,
                  "build_seconds": self.build_seconds, "variables": int(x.size), "constraints": int(lbg.size),
                  "costs": {c.name: float(t) for c, t in zip(self.costs, terms, strict=True)}}
        log.debug("dynamics NLP: %s in %d iterations, %.2f s", report["status"], report["iterations"],
                  report["seconds"])
        return Solution(parts["c"], parts["L"], parts["theta"], forces, parts["forces_bw"], points, force_points,
                        contacts.copy(), x, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel(),
                        report)
