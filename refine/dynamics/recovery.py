"""Full-body recovery: the articulated body brought onto the optimized COM, orientation and feet.

0. How far (:func:`pull`): the kinematic body and the optimized trajectory are two estimates of where the body is.
   The kinematic one is off by about its input's noise sigma_x (the kinematic fit's residual: 2-4 mm on mocap,
   2-3 cm on monocular estimates); the optimized COM by the body model's own error sigma_b (a segment table
   puts the COM of a given pose a few mm off the person's, :attr:`DynamicsConfig.body_com_sigma_m`). The body
   goes the share k = sigma_x^2 / (sigma_x^2 + sigma_b^2) of the way to the optimized orientation, its standing
   points and its COM keep the share 1 - k of their offsets from the optimized ones, never more than
   ``gap_max_m`` (:func:`bounded`), and the COM's gap is smoothed so that the joints' own COM falls as freely
   as the optimized one in flight and accelerates as it does within a looser bound in stance (:func:`com_goal`):
   an estimate moves nearly all the way, a precise capture keeps its own body within a few mm of the optimized
   trajectory.
1. Target pose per frame: the kinematic pose turned by k theta_t about its COM and carried onto the goal
   c*_t + g_t, y_t = c*_t + g_t + R(k theta_t) (x_k,t - c_k,t) (a rigid motion of a constant-length skeleton,
   so still a valid pose); standing contact points are replaced by their goals near the optimized ones p*, and
   the rest of a standing foot (its ankle, its other point when free) is carried by the mean of its standing
   points' moves, so that the foot's target keeps its shape (a free toe beside a standing heel would otherwise
   pull that heel off its point).
2. Inverse kinematics of the kinematic stage's skeleton to that target, frame by frame, with its
   floor terms (:func:`refine.kinematics.windows.solve_windows`); then again with every joint but
   the standing points carried by the remaining gap to the goal, so that the shift of
   step 3 is small (it moves standing feet too).
3. Each frame is translated by its remaining gap to the goal: the body model's COM is then exactly c* + g
   (COM is linear in a rigid translation). The written COM is c*, which the optimized forces make obey
   m c'' = sum f + m g exactly; the body's own COM is off it by g (reported, ``com_gap_*``), and so are
   its feet by the foot gap.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.linalg import solveh_banded
from scipy.spatial.transform import Rotation

from ..body import qpos_from_joints
from ..kinematics.skeleton import IDX, Skeleton
from ..kinematics.solve import FOOT, KinematicsConfig, Terms
from ..kinematics.windows import solve_windows
from ..motion import Motion
from .config import DynamicsConfig
from .problem import Solution
from .reference import Reference

IK_CONFIG = KinematicsConfig(sigma_data_m=0.01, absolute_weight=1.0, height_weight=0.0, max_iterations=15,
                             tolerance=3e-3, smooth_cutoff_hz=math.inf, planted_speed_mps=math.inf)
# the target's place, heights included, as firm as its shape; stopped at a 0.3 % cost decrease: on the 32
# force-plate files the same foot gap (0.54 mm) and COM gap (0.36 -> 0.37 mm) as at 1e-3, in 3 % less dynamics
# time (1e-4 cost 20 % more than 1e-3 for the same gaps). No smooth or planted term: the target is smooth and its
# standing points still, and without them each frame is its own small problem (a block-diagonal LM system): on the
# 8 forceplate + 8 noisy world files the mean foot gap 0.49 -> 0.28 mm, COM gap before the shift 0.34 -> 0.11 mm,
# dynamics skate 0.18 -> 0.00 %, W-MPJPE within 0.5 mm, 5 % less dynamics time
STANCE_POINT_WEIGHT = 10.0  # standing points within ~0.5 mm of p* (3: 2.5 mm)
COM_PASSES = 2  # a second IK carried by the first one's COM gap: the final shift shrinks ~3x
COM_PASS_ITERATIONS = 1  # the second moves the joints by the first's sub-millimetre COM gap: one step does it
# (on the 8 forceplate and 8 noisy world files: its 2-3 iterations -> 1 raised the mean foot gap 0.45 -> 0.49 mm and
# COM gap before the shift 0.28 -> 0.34 mm; skate, penetration, forces unchanged, W-MPJPE within 0.04 mm; 5 % less
# dynamics time)


def _landing_points(points: np.ndarray, on: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Targets of the contact points (T, 4, 3), NaN where free: the optimized point in stance, and in the
    swing frame just before a touch-down or after a lift-off the stance point raised to that frame's
    optimized height (the foot lands and lifts without sliding, as the kinematic stage's landing term
    asks), so the stance edge frames do not skate."""
    n = normal / np.linalg.norm(normal)
    out = np.where(on[..., None], points, np.nan)
    for edge, stance in (((~on[:-1]) & on[1:], 1), (on[:-1] & ~on[1:], -1)):  # touch-down, lift-off steps
        t, i = np.nonzero(edge)
        swing, held = (t, t + 1) if stance == 1 else (t + 1, t)
        lift = ((points[swing, i] - points[held, i]) @ n)[:, None] * n
        out[swing, i] = points[held, i] + lift
    return out


def _carry_feet(target: np.ndarray, points: np.ndarray, near: np.ndarray) -> None:
    """In place: the standing points of ``target`` (T, J, 3) onto ``points`` (T, 4, 3, NaN where free), and
    each standing foot's ankle and free point moved by the mean move of its standing points."""
    for side, cols in (("l", [0, 1]), ("r", [2, 3])):
        idx = [FOOT[c] for c in cols]
        held = near[:, cols]  # (T, 2)
        move = np.where(held[..., None], points[:, cols] - target[:, idx], 0.0).sum(axis=1)
        n = held.sum(axis=1)
        move = np.where(n[:, None] > 0, move / np.maximum(n, 1)[:, None], 0.0)  # (T, 3)
        target[:, IDX[f"{side}_ankle"]] += move
        target[:, idx] = np.where(held[..., None], points[:, cols], target[:, idx] + move[:, None])


def pull(input_noise_m: float, config: DynamicsConfig) -> float:
    """k = sigma_x^2 / (sigma_x^2 + sigma_b^2): the share of the way from the kinematic body to the optimized
    trajectory that the final body goes, sigma_x the kinematic fit's noise (inf: all the way), sigma_b
    ``body_com_sigma_m`` (above 0: :class:`DynamicsConfig` checks it)."""
    if math.isinf(input_noise_m):
        return 1.0
    vx = input_noise_m**2
    return float(vx / (vx + config.body_com_sigma_m**2))


def bounded(v: np.ndarray, bound: float) -> np.ndarray:
    """v / (1 + |v / bound|^4)^(1/4) per vector of the last axis: v itself while small, never longer than bound,
    and smooth in v (a clip would put a kink into the final motion where a gap reaches the bound)."""
    return v / (1.0 + (np.linalg.norm(v, axis=-1, keepdims=True) / bound) ** 4) ** 0.25


def com_goal(com_k: np.ndarray, com_opt: np.ndarray, fps: float, k: float, flight: np.ndarray,
             config: DynamicsConfig) -> np.ndarray:
    """c* + g (T, 3): the optimized COM and the share of the kinematic COM's offset d = c_k - c* that the final
    body keeps, g = argmin sum_t |g_t - g0_t|^2 + sigma_b^2 |g''_t / s_t|^2, g0 = :func:`bounded` ((1 - k) d,
    ``gap_max_m``), g'' the central second difference, s_t ``gap_accel_sigma_mps2`` in flight (the joints' own COM
    falls as freely as the optimized one) and ``gap_accel_stance_sigma_mps2`` in stance (their forces, m (c*'' + g''
    - g), within about that of the written ones: no jump where a flight's smoothing meets the stance); per axis one
    symmetric pentadiagonal system, linear in T; |g| <= g_max also after it."""
    g0 = bounded((1 - k) * (com_k - com_opt), config.gap_max_m)
    T = len(g0)
    sigma = np.where(flight[1:-1], config.gap_accel_sigma_mps2, config.gap_accel_stance_sigma_mps2)
    rows = (config.body_com_sigma_m * fps**2 / sigma) ** 2
    if T < 3 or not rows.any():
        return com_opt + g0
    # D2^T diag(rows) D2 (D2 the (T-2, T) second difference) as upper banded rows, offsets 2, 1, 0
    ab = np.zeros((3, T))
    ab[0, 2:] = rows
    ab[1, 1:-1] -= 2 * rows
    ab[1, 2:] -= 2 * rows
    ab[2, :-2] += rows
    ab[2, 1:-1] += 4 * rows
    ab[2, 2:] += rows
    ab[2] += 1.0
    g = solveh_banded(ab, g0)
    size = np.linalg.norm(g, axis=1, keepdims=True)
    return com_opt + g * np.minimum(1.0, config.gap_max_m / np.maximum(size, 1e-12))


def recover_body(motion: Motion, skeleton: Skeleton, ref: Reference, sol: Solution, input_noise_m: float = math.inf,
                 config: DynamicsConfig | None = None) -> tuple[Motion, dict[str, float | str | int]]:
    """The final motion on the optimized trajectory, and its gaps (m) and IK report. ``input_noise_m``: the
    kinematic fit's noise (infinite: the body goes all the way onto the optimized trajectory)."""
    config = config or DynamicsConfig()
    k = pull(input_noise_m, config)
    x_k = motion.joints
    goal = com_goal(ref.com, sol.com, motion.fps, k, ~sol.contacts.any(axis=1), config)
    turn = Rotation.from_rotvec(k * sol.theta).as_matrix()  # (T, 3, 3)
    target = goal[:, None] + np.einsum("tab,tjb->tja", turn, x_k - ref.com[:, None])
    on = sol.contacts
    points = _landing_points(sol.points, on, ref.floor.normal)
    near = ~np.isnan(points[..., 0])
    points = np.where(near[..., None], points + bounded((1 - k) * (x_k[:, FOOT] - points), config.gap_max_m), np.nan)
    w = np.ones(x_k.shape[:2])
    w[:, FOOT] = np.where(near, STANCE_POINT_WEIGHT, 1.0)
    _carry_feet(target, points, near)
    q = skeleton.initial_params(target)
    passes = []
    for p in range(COM_PASSES):  # carry the free joints by the gap to the goal, the standing points stay on theirs
        ik_config = IK_CONFIG if p == 0 else dataclasses.replace(IK_CONFIG, max_iterations=COM_PASS_ITERATIONS)
        terms = Terms(target, w, False, motion.fps, on, ref.floor.normal, ref.floor.point, ik_config,
                      support=ref.support)
        q, ik = solve_windows(skeleton, q, terms)
        passes.append(ik)
        x, _ = skeleton.forward(q)
        com = ref.body.com(qpos_from_joints(ref.body, x, motion.joint_names))
        target = target + (goal - com)[:, None]
        target[:, FOOT] = np.where(near[..., None], points, target[:, FOOT])
    shift = np.linalg.norm(goal - com, axis=1)
    x = x + (goal - com)[:, None]
    com_gap = np.linalg.norm(goal - sol.com, axis=1)
    foot = x[:, FOOT]
    foot_gap = np.linalg.norm(foot - sol.points, axis=2)[on] if on.any() else np.zeros(1)
    report = {"ik_status": passes[0]["status"], "ik_iterations": sum(p["iterations"] for p in passes),
              "recovery_pull": k, "com_gap_mean_m": float(com_gap.mean()), "com_gap_max_m": float(com_gap.max()),
              "final_shift_mean_m": float(shift.mean()), "final_shift_max_m": float(shift.max()),
              "foot_gap_mean_m": float(foot_gap.mean()), "foot_gap_max_m": float(foot_gap.max()),
              "pelvis_shift_max_m": float(np.linalg.norm(x[:, IDX["pelvis"]] - x_k[:, IDX["pelvis"]], axis=1).max())}
    return motion.with_joints(x), report
