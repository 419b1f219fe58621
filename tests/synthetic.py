"""Synthetic motions with known contacts, for tests that must not depend on data files."""

from __future__ import annotations

import numpy as np

from refine.motion import Motion
from refine.skeletons import CANONICAL_JOINTS


def synthetic_walk(fps: float = 60.0, seconds: float = 4.0, speed: float = 1.2, cycle: float = 1.1,
                   duty: float = 0.62) -> tuple[Motion, np.ndarray]:
    """A procedural walk with known foot contact: each foot planted for ``duty`` of a gait cycle,
    the other half-cycle out of phase; swing moves it forward on a 10 cm arc."""
    t = np.arange(int(seconds * fps)) / fps
    T = len(t)
    J = {n: np.zeros((T, 3)) for n in CANONICAL_JOINTS}
    stride = speed * cycle
    contact = np.zeros((T, 2), bool)
    for k, (side, phase0) in enumerate((("l", 0.0), ("r", 0.5))):
        y = 0.1 if side == "l" else -0.1
        phase = (t / cycle + phase0) % 1.0
        n_cycle = np.floor(t / cycle + phase0)
        stance = phase < duty
        contact[:, k] = stance
        s = np.where(stance, 0.0, (phase - duty) / (1 - duty))  # swing progress 0..1
        base = n_cycle * stride + np.where(stance, 0.0, s * stride)
        ankle_x = base - phase0 * stride
        lift = np.where(stance, 0.0, 0.10 * np.sin(np.pi * s))
        J[f"{side}_ankle"] = np.stack([ankle_x, np.full(T, y), 0.08 + lift], 1)
    pelvis_x = speed * t - 0.25 * stride
    for side, y in (("l", 0.09), ("r", -0.09)):
        hip = np.stack([pelvis_x, np.full(T, y), np.full(T, 0.92) + 0.02 * np.cos(4 * np.pi * t / cycle)], 1)
        J[f"{side}_hip"] = hip
        a = J[f"{side}_ankle"]
        mid = 0.5 * (hip + a)
        J[f"{side}_knee"] = mid + [0.05, 0, 0]
    return Motion(_completed(J), CANONICAL_JOINTS, fps), contact


def _completed(J: dict[str, np.ndarray]) -> np.ndarray:
    """(T, J, 3) in canonical order from ankles, knees and hips: heels and toes fixed to the ankles, a rigid
    upper body on the hips (arms hanging, neck and head above the pelvis)."""
    for side in "lr":
        J[f"{side}_heel"] = J[f"{side}_ankle"] + [-0.06, 0, -0.05]
        J[f"{side}_toe"] = J[f"{side}_ankle"] + [0.14, 0, -0.06]
        J[f"{side}_shoulder"] = J[f"{side}_hip"] + [0.0, 0.08 if side == "l" else -0.08, 0.5]
        J[f"{side}_elbow"] = J[f"{side}_shoulder"] + [0, 0, -0.28]
        J[f"{side}_wrist"] = J[f"{side}_elbow"] + [0.05, 0, -0.25]
    J["pelvis"] = 0.5 * (J["l_hip"] + J["r_hip"])
    J["neck"] = J["pelvis"] + [0, 0, 0.55]
    J["head"] = J["neck"] + [0, 0, 0.22]
    return np.stack([J[n] for n in CANONICAL_JOINTS], 1)


def synthetic_jump(fps: float = 100.0, v0: float = 2.5, rest: float = 0.4, push: float = 0.15
                   ) -> tuple[Motion, np.ndarray]:
    """A vertical jump from a crouch with constant bone lengths: still; a push-off of ``push`` seconds that extends
    the legs until the hips rise at ``v0`` while the body's COM already decelerates at g (the floor's push has
    fallen to nothing at take-off, as a force plate shows it); a free flight; a landing that mirrors the push-off;
    still again. The hips follow a cubic in time, so the COM's acceleration is continuous at take-off and
    landing. Returns the motion and its flight frames (T,) bool (every foot point off the floor)."""
    from refine.body.pose import body_and_com

    g = 9.81

    def stance_pose(s: np.ndarray, extension: float) -> np.ndarray:
        T, half = len(s), 0.43  # thigh = shank = half
        J = {n: np.zeros((T, 3)) for n in CANONICAL_JOINTS}
        hip_z = 0.08 + 0.84 - extension + s
        for side, y in (("l", 0.1), ("r", -0.1)):
            ankle = np.stack([np.zeros(T), np.full(T, y), np.full(T, 0.08)], 1)
            hip = np.stack([np.zeros(T), np.full(T, 0.9 * y), hip_z], 1)
            forward = np.sqrt(half**2 - ((hip_z - 0.08) / 2) ** 2)
            J[f"{side}_ankle"], J[f"{side}_hip"] = ankle, hip
            J[f"{side}_knee"] = 0.5 * (hip + ankle) + forward[:, None] * [1.0, 0, 0]
        return _completed(J)

    near_straight = stance_pose(np.array([0.0, 1e-3]), 1e-3)
    _, com = body_and_com(near_straight, CANONICAL_JOINTS, 1.0)
    k = (com[1, 2] - com[0, 2]) / 1e-3  # the COM's rise per hip rise near full extension
    # hips s(tau) = c2 tau^2 + c3 tau^3: s'(push) = v0, k s''(push) = -g
    c3 = -(g / k + v0 / push) / (3 * push)
    c2 = (v0 - 3 * c3 * push**2) / (2 * push)
    extension = c2 * push**2 + c3 * push**3
    v_com = k * v0
    flight_s = 2 * v_com / g
    t = np.arange(int((2 * rest + 2 * push + flight_s) * fps)) / fps
    tau_up, tau_air, tau_down = t - rest, t - rest - push, t - rest - push - flight_s

    def hips(tau: np.ndarray) -> np.ndarray:
        return c2 * tau**2 + c3 * tau**3

    s = np.select([tau_up < 0, tau_air < 0, tau_down < 0, tau_down < push],
                  [0.0, hips(tau_up), extension, hips(push - tau_down)], 0.0)
    lift = np.where((tau_air >= 0) & (tau_down < 0), v_com * tau_air - g * tau_air**2 / 2, 0.0)
    joints = stance_pose(s, extension) + lift[:, None, None] * np.array([0, 0, 1.0])
    return Motion(joints, CANONICAL_JOINTS, fps), lift > 0


def synthetic_squat(fps: float = 60.0, seconds: float = 6.0, depth: float = 0.3, period: float = 2.0) -> Motion:
    """Squats with the feet in place, as a balanced squatter does them: the hips go down by ``depth`` and up again
    every ``period`` seconds and back as far as keeps the body-model COM above the middle of the feet (heel-toe
    midpoints) in every frame; the knees forward (thigh = shank)."""
    from refine.body.pose import body_and_com

    t = np.arange(int(seconds * fps)) / fps
    T, half = len(t), 0.43
    hip_z = 0.92 - depth * 0.5 * (1 - np.cos(2 * np.pi * t / period))
    hip_x = np.zeros(T)
    for _ in range(6):  # the hips back until the COM stands over the feet: it moves with them, a little less
        J = {n: np.zeros((T, 3)) for n in CANONICAL_JOINTS}
        for side, y in (("l", 0.1), ("r", -0.1)):
            ankle = np.stack([np.zeros(T), np.full(T, y), np.full(T, 0.08)], 1)
            hip = np.stack([hip_x, np.full(T, 0.9 * y), hip_z], 1)
            reach = np.linalg.norm(hip - ankle, axis=1)
            forward = np.sqrt(np.maximum(half**2 - (reach / 2) ** 2, 0.0))
            knee_dir = np.stack([hip_z - 0.08, np.zeros(T), -hip_x], 1) / reach[:, None]  # normal to the leg, forward
            J[f"{side}_ankle"], J[f"{side}_hip"] = ankle, hip
            J[f"{side}_knee"] = 0.5 * (hip + ankle) + forward[:, None] * knee_dir
        joints = _completed(J)
        _, com = body_and_com(joints, CANONICAL_JOINTS, 1.0)
        mid = 0.5 * (joints[:, CANONICAL_JOINTS.index("l_heel")] + joints[:, CANONICAL_JOINTS.index("l_toe")])
        hip_x -= 1.5 * (com[:, 0] - mid[:, 0])
    return Motion(joints, CANONICAL_JOINTS, fps)
