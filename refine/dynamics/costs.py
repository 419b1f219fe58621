"""Costs of the trajectory optimization, one class each, mapped over frame windows like the
constraints. Each is a time integral sum_t dt |r_t / sigma|^2 with sigma from :class:`DynamicsConfig`.
"""

from __future__ import annotations

import math

import casadi as ca

from .config import DynamicsConfig
from .part import Part
from .reference import ANGMOM_TARGET_K, COM_K, GRAVITY_MPS2, HELD, IMPACT, POINTS_K, QUIET
from .variables import Frame


class Cost(Part):
    """expr = |residual|^2 / (sigma^2 fps) per window, sigma the config field named ``scale``."""

    scale = ""

    @staticmethod
    def applies(config: DynamicsConfig) -> bool:
        """Whether the problem has this cost under ``config`` (every cost but one always does)."""
        return True

    def residual(self, frames: list[Frame], params: list[ca.SX]) -> ca.SX:
        raise NotImplementedError

    @property
    def sigma(self) -> float:
        return float(getattr(self.config, self.scale))

    def expr(self, frames: list[Frame], params: list[ca.SX]) -> ca.SX:
        return ca.sumsqr(self.residual(frames, params)) / (self.sigma**2 * self.ref.fps)


class ComTracking(Cost):
    """|c - c_k| / com_sigma_m."""

    name = "com tracking"
    scale = "com_sigma_m"

    def residual(self, frames, params):
        return frames[0].c - params[0][COM_K]


class OrientationTracking(Cost):
    """|theta| / orientation_sigma_rad: the body turns little beyond the kinematic motion."""

    name = "orientation tracking"
    scale = "orientation_sigma_rad"

    def residual(self, frames, params):
        return frames[0].theta


class AngularMomentumTracking(Cost):
    """|L - L_k| / angmom_sigma; in quiet stance |L| / angmom_sigma (there L_k is the noise of the joints'
    velocities: a squat or a stance turns the body very little)."""

    name = "angular momentum tracking"
    scale = "angmom_sigma"

    def residual(self, frames, params):
        return frames[0].angmom - params[0][ANGMOM_TARGET_K]


class PointTracking(Cost):
    """|p_i - p_k,i| / point_sigma_m, floor coordinates, stance and swing alike."""

    name = "point tracking"
    scale = "point_sigma_m"

    def residual(self, frames, params):
        return frames[0].points - params[0][POINTS_K]


class ForceRate(Cost):
    """|f_i,t+1 - f_i,t| fps / force_rate_sigma_bw_s (body weights per second); across touch-down and
    lift-off too unless ``smooth_touchdown`` is off (then a touch-down may load a point at once); the scale
    grows through an impact (:meth:`~refine.dynamics.reference.Reference.impact_scale`)."""

    name, window = "force rate", 2
    scale = "force_rate_sigma_bw_s"

    def residual(self, frames, params):
        (a, b), held = frames, params[0][HELD]
        return ca.vertcat(*[held[i] * (b.f(i) - a.f(i)) for i in range(4)]) * self.ref.fps


class ComJerk(Cost):
    """|c'''| / jerk_sigma_mps3, written through the forces: the dynamics give c''_t = g F_t + g_vec
    (F_t the total force in body weights), so the third difference (c_t+2 - 3 c_t+1 + 3 c_t - c_t-1)
    fps^3 equals g fps (F_t+1 - F_t) at every feasible point. On the forces its Hessian is O(1)
    instead of O(fps^6) on the COM, which keeps the KKT system well scaled. Its scale grows through an impact
    like the force rate's; with impacts off (``impact_speed_mps`` infinite) it has no per-step weight, so its
    Hessian is a constant, summed once (:mod:`refine.dynamics.assembly`)."""

    name, window = "com jerk", 2
    scale = "jerk_sigma_mps3"

    def residual(self, frames, params):
        a, b = frames
        weight = params[0][IMPACT] if math.isfinite(self.config.impact_speed_mps) else 1.0
        return weight * sum((b.f(i) - a.f(i) for i in range(4)), ca.SX.zeros(3)) * GRAVITY_MPS2 * self.ref.fps


SOLE_SCALE_M = 0.05  # a sole moment costs like a body weight this far off the heel-toe line


class ForceRegularizer(Cost):
    """Tangential forces, the one free combination of the pyramid weights, the toes' pad positions s and the
    feet's sole moments m (/ SOLE_SCALE_M: a body weight that far off the heel-toe line), / force_sigma_bw.

    |(f_t1, f_t2)| prefers the least friction among equal motions; beta_1 + beta_2 - beta_3 - beta_4
    is the direction of beta that changes no force (E has rank 3), held at 0 for a well-posed
    problem; s (<= 1), weighed like that many body weights, is free where its toe carries no force and is
    otherwise left to the angular dynamics, and so is m within the bound its foot's load sets (SoleMoment).
    Normal forces are not penalized, so support is not biased below body weight."""

    name = "force regularizer"
    scale = "force_sigma_bw"

    def residual(self, frames, params):
        fr = frames[0]
        rows = []
        for i in range(4):
            b = fr.beta(i)
            rows += [fr.f(i)[:2], b[0] + b[1] - b[2] - b[3]]
        return ca.vertcat(*rows, fr.pad(0), fr.pad(1), fr.sole(0) / SOLE_SCALE_M, fr.sole(1) / SOLE_SCALE_M)


class QuietStance(Cost):
    """In quiet stance (:meth:`~refine.dynamics.reference.Reference.quiet`) |sum_i f_i along the floor| /
    quiet_force_sigma_bw: standing on both feet, the body pushes down, hardly sideways. Without it an estimate's
    COM wiggle of a few mm at 1-2 Hz, which the jerk and force-rate priors barely charge, needs sideways force
    whose roll torque, from 0.8 m up over a 0.36 m stance, moves ~5x that load between the feet (a noisy
    squat's left share swung 0.16-0.89 where the plates held 0.50 +- 0.03). Only built where the motion has
    quiet stance (:meth:`applies`): its Hessian couples the four points' forces."""

    name = "quiet stance"

    @property
    def sigma(self) -> float:
        return 1.0  # the weight is the frame's parameter

    @staticmethod
    def applies(config: DynamicsConfig) -> bool:
        return math.isfinite(config.quiet_stance_s)

    def residual(self, frames, params):
        fr = frames[0]
        return params[0][QUIET] * (fr.f(0) + fr.f(1) + fr.f(2) + fr.f(3))[:2]


COSTS = (ComTracking, OrientationTracking, AngularMomentumTracking, PointTracking, ForceRate, ComJerk,
         ForceRegularizer, QuietStance)
