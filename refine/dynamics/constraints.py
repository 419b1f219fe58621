"""Constraints of the trajectory optimization, one class each.

A part sees a window of consecutive frames (:class:`~refine.dynamics.variables.Frame` symbols and
their reference parameters) and returns its rows for that window; the problem maps it over the
sequence. ``bounds`` turns a contact schedule into the rows' bounds. Forces are in body weights
W = m g in the floor frame R = [e1 e2 n]: world force W R f_i, world point p0 + R p_i.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .config import DynamicsConfig
from .part import Part
from .reference import ANGMOM_K, AXIS_K, GRAVITY_MPS2, HIPS_K, INERTIA_INV, PAD_K, Reference
from .variables import Frame


class Constraint(Part):
    """lb <= expr <= ub, ``rows`` per window."""

    rows = 0

    def __init__(self, ref: Reference, config: DynamicsConfig):
        super().__init__(ref, config)
        self.R, self.p0 = ca.DM(ref.frame), ca.DM(ref.floor.point)

    def bounds(self, contacts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, n_windows) lower and upper bounds; equality by default."""
        n = len(self.starts(len(contacts)))
        return np.zeros((self.rows, n)), np.zeros((self.rows, n))

    def world(self, p: ca.SX) -> ca.SX:
        """A point in floor coordinates, in the world."""
        return self.p0 + self.R @ p

    def world_point(self, fr: Frame, i: int) -> ca.SX:
        return self.world(fr.p(i))

    def force_point(self, fr: Frame, q: ca.SX, i: int) -> ca.SX:
        """Where point i's force acts, world: the point itself, or for a toe p_i + s d along its pad
        (:mod:`~refine.dynamics.variables`; d from the frame's parameters ``q``)."""
        if i % 2 == 0:
            return self.world_point(fr, i)
        foot, pad = i // 2, q[PAD_K]
        return self.world(fr.p(i) + fr.pad(foot) * ca.vertcat(pad[2 * foot], pad[2 * foot + 1], 0))

    def total_force_bw(self, fr: Frame) -> ca.SX:
        return self.R @ (fr.f(0) + fr.f(1) + fr.f(2) + fr.f(3))


class LinearDynamics(Constraint):
    """m c''_t = sum_i F_it + m g, c''_t = fps^2 (c_t+1 - 2 c_t + c_t-1), in body weights."""

    name, window, rows = "linear dynamics", 3, 3

    def expr(self, frames, params):
        a, b, c = frames
        acc = (a.c - 2 * b.c + c.c) * self.ref.fps**2
        return (acc - ca.DM(self.ref.gravity)) / GRAVITY_MPS2 - self.total_force_bw(b)


class EndForces(Constraint):
    """The end frames carry their neighbour's total force (their c'' is taken as the neighbour's)."""

    name, window, rows = "end forces", 2, 3

    def starts(self, T):
        return [0, T - 2]

    def expr(self, frames, params):
        return self.total_force_bw(frames[0]) - self.total_force_bw(frames[1])


class AngularDynamics(Constraint):
    """dL/dt = sum_i (a_i - c) x F_i + sum_feet m a by the trapezoid rule, in W x 1 m, with a_i where point i's
    force acts (:meth:`Constraint.force_point`) and m a the moment of a foot's load spread across its sole
    about its heel -> toe axis a (:class:`SoleMoment`)."""

    name, window, rows = "angular dynamics", 2, 3

    def torque_bw(self, fr: Frame, q: ca.SX) -> ca.SX:
        axis = q[AXIS_K]
        spread = sum((fr.sole(f) * ca.vertcat(axis[2 * f], axis[2 * f + 1], 0) for f in range(2)), ca.SX.zeros(3))
        return sum((ca.cross(self.force_point(fr, q, i) - fr.c, self.R @ fr.f(i)) for i in range(4)),
                   self.R @ spread)

    def expr(self, frames, params):
        (a, b), (qa, qb) = frames, params
        return ((b.angmom - a.angmom) * self.ref.fps / self.ref.weight
                - 0.5 * (self.torque_bw(a, qa) + self.torque_bw(b, qb)))


class SoleMoment(Constraint):
    """|m_foot| <= w f_n,foot with w = sole_half_width x the foot's heel-toe length: the load's centre of pressure
    across the foot stays on its sole, within w of the heel-toe line (both rows >= 0)."""

    name, window, rows = "sole moment", 1, 4

    def expr(self, frames, params):
        (fr,) = frames
        rows = []
        for foot in range(2):
            w = self.config.sole_half_width * float(self.ref.heel_toe[foot])
            normal = fr.f(2 * foot)[2] + fr.f(2 * foot + 1)[2]
            rows += [w * normal - fr.sole(foot), w * normal + fr.sole(foot)]
        return ca.vertcat(*rows)

    def bounds(self, contacts):
        n = len(contacts)
        return np.zeros((self.rows, n)), np.full((self.rows, n), np.inf)


class OrientationKinematics(Constraint):
    """theta' = omega - omega_k = I_k^-1 (L - L_k) (the composite inertia of the kinematic pose), trapezoid."""

    name, window, rows = "orientation kinematics", 2, 3

    def expr(self, frames, params):
        def omega(fr: Frame, q: ca.SX) -> ca.SX:
            return ca.reshape(q[INERTIA_INV], 3, 3).T @ (fr.angmom - q[ANGMOM_K])

        (a, b), (qa, qb) = frames, params
        return (b.theta - a.theta) * self.ref.fps - 0.5 * (omega(a, qa) + omega(b, qb))


class Stillness(Constraint):
    """A point in contact at t and t+1 does not move along the floor: p_i,t+1 - p_i,t = 0 (u, v)."""

    name, window, rows = "stance stillness", 2, 8

    def expr(self, frames, params):
        a, b = frames
        return ca.vertcat(*[(b.p(i) - a.p(i))[:2] for i in range(4)])

    def bounds(self, contacts):
        still = np.repeat((contacts[1:] & contacts[:-1]).T, 2, axis=0)  # (8, T-1)
        return np.where(still, 0.0, -np.inf), np.where(still, 0.0, np.inf)


class HeelToeDistance(Constraint):
    """|p_heel - p_toe| = the foot's heel-toe length (squared), each foot, every frame but those where
    both points stand still since the frame before: there stillness already fixes the distance, and
    the repeated row would make the constraint Jacobian rank-deficient (one dependent row per frame
    of flat-footed stance, which made MUMPS pivot and fill in)."""

    name, window, rows = "heel-toe distance", 1, 2

    def expr(self, frames, params):
        (fr,) = frames
        rows = []
        for foot in range(2):
            d = fr.p(2 * foot) - fr.p(2 * foot + 1)
            rows.append(ca.dot(d, d) - float(self.ref.heel_toe[foot]) ** 2)
        return ca.vertcat(*rows)

    def bounds(self, contacts):
        still = np.zeros((len(contacts), 4), dtype=bool)
        still[1:] = contacts[1:] & contacts[:-1]
        held = (still[:, 0::2] & still[:, 1::2]).T  # (2, T): both points of the foot still
        return np.where(held, -np.inf, 0.0), np.where(held, np.inf, 0.0)


class LegReach(Constraint):
    """|p_i - hip_i| <= reach_i with the hip carried by the COM, hip_i = c + (hip_k - c_k)."""

    name, window, rows = "leg reach", 1, 4

    def expr(self, frames, params):
        (fr,), (q,) = frames, params
        rows = []
        for i in range(4):
            d = self.world_point(fr, i) - fr.c - q[HIPS_K][3 * i: 3 * i + 3]
            rows.append(ca.dot(d, d) - float(self.ref.reach[i]) ** 2)
        return ca.vertcat(*rows)

    def bounds(self, contacts):
        n = len(contacts)
        return np.full((self.rows, n), -np.inf), np.zeros((self.rows, n))


CONSTRAINTS = (LinearDynamics, EndForces, AngularDynamics, SoleMoment, OrientationKinematics, Stillness,
               HeelToeDistance, LegReach)
