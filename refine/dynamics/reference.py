"""What the trajectory optimization tracks: centroidal quantities of the kinematic fit, per frame.

From the body model posed on the kinematic joints (MuJoCo): the COM c_k, the composite inertia
I_k about it (``mj_crb``) and the angular momentum L_k about it (``subtree_angmom``); from the
joints: the four contact points and their hips; from the floor: an orthonormal frame
[e1 e2 n] with n the floor's upward normal, which is also the direction opposite gravity.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..body import BodyModel, estimate_bone_lengths, qpos_from_joints
from ..contacts.schedule import ContactSchedule
from ..floor import Floor
from ..gaps import nan_runs
from ..metrics.forces import GRAVITY_MPS2
from ..motion import Motion
from ..signal import com_acceleration, lowpass
from ..skeletons import CONTACT_POINTS
from .config import DynamicsConfig

N_PARAMS = 56
COM_K, ANGMOM_K, INERTIA_INV, POINTS_K, HIPS_K = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 27), slice(27, 39)
HELD = slice(39, 43)  # per point: force-rate weight from t to t+1 (see params)
IMPACT = slice(43, 44)  # COM-jerk weight from t to t+1 (see params)
PAD_K = slice(44, 48)  # per foot: its toe pad along the floor (u, v) (see params)
AXIS_K = slice(48, 52)  # per foot: the unit heel -> toe direction along the floor (u, v) (see params)
ANGMOM_TARGET_K = slice(52, 55)  # the angular momentum tracked: L_k, 0 in quiet stance (see params)
QUIET = slice(55, 56)  # 1 / quiet_force_sigma_bw in quiet stance, else 0 (see params)
HIP_OF = ("l_hip", "l_hip", "r_hip", "r_hip")
KNEE_OF = ("l_knee", "l_knee", "r_knee", "r_knee")
ANKLE_OF = ("l_ankle", "l_ankle", "r_ankle", "r_ankle")


def floor_frame(normal: np.ndarray) -> np.ndarray:
    """3x3 rotation whose columns are two tangents e1, e2 and the normal n (e1 along the world x
    direction projected on the floor, or y when x is nearly normal)."""
    n = normal / np.linalg.norm(normal)
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ n) * n
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(n, e1), n], axis=1)


@dataclass(frozen=True, eq=False)
class Reference:
    """Per-frame targets and constants of one trajectory optimization (SI units, world frame)."""

    fps: float
    mass: float
    com: np.ndarray  # (T, 3)
    inertia: np.ndarray  # (T, 3, 3) about the COM
    angmom: np.ndarray  # (T, 3) about the COM
    points: np.ndarray  # (T, 4, 3) kinematic contact points
    hips: np.ndarray  # (T, 4, 3) the hip of each contact point's leg
    contacts: np.ndarray  # (T, 4) bool
    floor: Floor
    reach: np.ndarray  # (4,) hip-to-point distance the leg cannot exceed, m
    heel_toe: np.ndarray  # (2,) heel-toe distance per foot, m
    body: BodyModel
    ends: tuple[bool, bool] = (True, True)  # whether the first / last frame is an end of the motion (not a seam)

    @property
    def n_frames(self) -> int:
        return len(self.com)

    @property
    def weight(self) -> float:
        return self.mass * GRAVITY_MPS2

    @property
    def frame(self) -> np.ndarray:
        return floor_frame(self.floor.normal)

    @property
    def gravity(self) -> np.ndarray:
        return -GRAVITY_MPS2 * self.floor.normal / np.linalg.norm(self.floor.normal)

    @property
    def support(self) -> np.ndarray:
        """(T, 4) height above the floor of the support under each kinematic contact point (0, or a raised
        level of the floor it stands on: :meth:`refine.floor.Floor.support`)."""
        return self.floor.support_under(self.points)

    def support_demand_bw(self) -> np.ndarray:
        """(T,) normal support the kinematic COM asks for, m (c''_k - g) . n / (m g) in body weights (central
        second differences, as the output's residual is measured; not clipped): ~0 in flight, ~1 standing."""
        return ((com_acceleration(self.com, self.fps) - self.gravity) @ self.frame[:, 2]) / GRAVITY_MPS2

    def window(self, start: int, stop: int) -> Reference:
        """Frames [start, stop) with the same constants (fps, mass, floor, reach, heel-toe, body); an end of the
        window is an end of the motion only where it is one here."""
        cut = slice(start, stop)
        ends = (self.ends[0] and start <= 0, self.ends[1] and stop >= self.n_frames)
        return replace(self, com=self.com[cut], inertia=self.inertia[cut], angmom=self.angmom[cut],
                       points=self.points[cut], hips=self.hips[cut], contacts=self.contacts[cut], ends=ends)

    def landings(self, contacts: np.ndarray) -> list[tuple[int, float]]:
        """Touch-downs that end a flight (no point in contact in the frame before): (frame, speed m/s of the
        kinematic COM towards the floor over the last flight step)."""
        h = self.com @ self.floor.normal
        return [(t, float((h[t - 2] - h[t - 1]) * self.fps)) for _, t in nan_runs(~contacts.any(axis=1))
                if 2 <= t < self.n_frames]

    def impact_scale(self, contacts: np.ndarray, speed_mps: float, seconds: float) -> np.ndarray:
        """(T,) factor >= 1 on the force-rate and COM-jerk scales of each step t -> t+1: for a landing faster
        than ``speed_mps`` (:meth:`landings`), speed / ``speed_mps`` from the step into the touch-down frame
        until ``seconds`` after it; 1 elsewhere."""
        scale = np.ones(self.n_frames)
        n = max(1, round(seconds * self.fps))
        for t, speed in self.landings(contacts):
            if speed > speed_mps:
                scale[t - 1: t + n] = np.maximum(scale[t - 1: t + n], speed / speed_mps)
        return scale

    def quiet(self, contacts: np.ndarray, seconds: float, demand_bw: float) -> np.ndarray:
        """(T,) frames of quiet stance: both feet standing and the kinematic COM's support demand
        (:meth:`support_demand_bw`, low-passed at 2 Hz) within ``demand_bw`` of body weight, for at least
        ``seconds`` on end (a squat, standing; a walk's double support is shorter, a landing loads more)."""
        both = (contacts[:, 0] | contacts[:, 1]) & (contacts[:, 2] | contacts[:, 3])
        steady = np.abs(lowpass(self.support_demand_bw(), self.fps, 2.0) - 1.0) < demand_bw
        out = np.zeros(self.n_frames, bool)
        for s, e in nan_runs(both & steady):
            out[s:e] = e - s >= seconds * self.fps
        return out

    def end_scale(self, seconds: float, factor: float) -> np.ndarray:
        """(T,) factor on the force-rate scale of each step t -> t+1: ``factor`` over the first and last
        ``seconds`` of the motion (a window's seam is no end), 1 elsewhere."""
        scale = np.ones(self.n_frames)
        n = min(round(seconds * self.fps), self.n_frames)
        if n and self.ends[0]:
            scale[:n] = factor
        if n and self.ends[1]:
            scale[-n - 1:] = factor
        return scale

    def params(self, contacts: np.ndarray, config: DynamicsConfig) -> np.ndarray:
        """Per-frame numbers the parts read, (N_PARAMS, T): c_k (3), L_k (3), I_k^-1 (9, row-major),
        kinematic contact points in floor coordinates (4 x 3, height clipped at 0), hip - c_k (4 x 3),
        the force-rate weight of each point from t to t+1 (4), the COM-jerk weight from t to t+1 (1), each
        foot's toe pad (2 x 2): ``config.toe_pad`` x (toe - heel) of the kinematic points along the floor (u, v),
        and its axis (2 x 2): the unit direction of the same; the angular momentum to track (3): L_k, 0 in quiet
        stance (:meth:`quiet`), and the quiet-stance weight (1): 1 / ``config.quiet_force_sigma_bw`` there, 0
        elsewhere.
        The force-rate weight is 1, or with ``config.smooth_touchdown`` off, 1 only while the schedule
        ``contacts`` (T, 4) keeps the point in stance; both weights are divided by :meth:`impact_scale`, the
        force-rate weight also by :meth:`end_scale`."""
        T = self.n_frames
        held = np.zeros((T, 4))
        held[:-1] = 1.0 if config.smooth_touchdown else contacts[1:] & contacts[:-1]
        impact = 1.0 / self.impact_scale(contacts, config.impact_speed_mps, config.impact_s)
        held *= (impact / self.end_scale(config.ends_s, config.ends_force_rate_scale))[:, None]
        pts = (self.points - self.floor.point) @ self.frame
        pts[..., 2] = np.maximum(pts[..., 2], 0.0)
        hip = self.hips - self.com[:, None]
        foot = pts[:, 1::2, :2] - pts[:, 0::2, :2]  # the feet's heel -> toe along the floor
        axis = foot / np.maximum(np.linalg.norm(foot, axis=-1, keepdims=True), 1e-9)
        quiet = self.quiet(contacts, config.quiet_stance_s, config.quiet_demand_bw)[:, None]
        return np.concatenate([self.com, self.angmom, np.linalg.inv(self.inertia).reshape(T, 9),
                               pts.reshape(T, 12), hip.reshape(T, 12), held, impact[:, None],
                               (config.toe_pad * foot).reshape(T, 4), axis.reshape(T, 4),
                               np.where(quiet, 0.0, self.angmom), quiet / config.quiet_force_sigma_bw], axis=1).T

    @staticmethod
    def from_motion(motion: Motion, contacts: ContactSchedule, floor: Floor, mass: float,
                    sex: str = "male") -> Reference:
        joints, names = motion.joints, motion.joint_names
        body = BodyModel.build(estimate_bone_lengths(joints, names), mass=mass, sex=sex)
        qpos = qpos_from_joints(body, joints, names)  # posed once for COM, inertia and momentum
        pts = motion.select(CONTACT_POINTS)
        hips, knees, ankles = motion.select(HIP_OF), motion.select(KNEE_OF), motion.select(ANKLE_OF)

        def med(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return np.median(np.linalg.norm(a - b, axis=-1), axis=0)

        reach = med(hips, knees) + med(knees, ankles) + med(ankles, pts)  # the straight leg
        heel_toe = med(pts[:, [0, 2]], pts[:, [1, 3]])
        return Reference(motion.fps, float(mass), body.com(qpos), body.composite_inertia(qpos),
                         body.angular_momentum(qpos, motion.fps), pts, hips, contacts.labels.copy(), floor,
                         reach, heel_toe, body)
