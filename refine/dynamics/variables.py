"""The decision variables: one column z_t per frame, the same layout for every contact schedule.

z_t = [c (3), L (3), theta (3), beta_1..beta_4 (4 x 4), p_1..p_4 (4 x 3), s_l, s_r, m_l, m_r]:

- c: COM, world, m; L: angular momentum about the COM, world, kg m^2/s;
- theta: the body's extra rotation beyond the kinematic motion (rotation vector, rad);
- beta_i >= 0: weights of the four edges of point i's friction pyramid; its force in the floor
  frame (t1, t2, n) is f_i = E beta_i, E = [[mu, -mu, 0, 0], [0, 0, mu, -mu], [1, 1, 1, 1]], in body
  weights: friction holds by bounds alone. The pyramid's section is |f_t1| + |f_t2| <= mu f_n, the largest
  square inside the cone |f_t| <= mu f_n (its corners on it);
- p_i: contact point i in the floor frame (u, v, height above the floor), m;
- s_l, s_r in [0, 1]: where along its pad a standing toe's force acts, p_toe + s d (d: the toe pad of
  :meth:`~refine.dynamics.reference.Reference.params`, ahead of the toe point along the foot);
- m_l, m_r: the moment about each foot's heel -> toe axis that its load's spread across the sole adds, W x 1 m
  (:class:`~refine.dynamics.constraints.SoleMoment` keeps its centre of pressure on the sole).

The contact schedule enters through bounds only (:func:`bounds`): in stance a point's height is
that of its support (0 on the floor, a raised level's height on a box) and
0 <= beta <= max_force_bw / 4 (so f_n <= max_force_bw) and a toe's 0 <= s <= 1; in swing beta = 0,
the height >= 0, s = 0 and the foot's m = 0.
That a standing point stays still is a constraint whose bounds the schedule sets.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .config import DynamicsConfig

N_Z = 41
C, L, THETA = slice(0, 3), slice(3, 6), slice(6, 9)
B = [slice(9 + 4 * i, 13 + 4 * i) for i in range(4)]
P = [slice(25 + 3 * i, 28 + 3 * i) for i in range(4)]
PAD = slice(37, 39)  # s of the left and right toe
SOLE = slice(39, 41)  # m of the left and right foot


def edges(mu: float) -> np.ndarray:
    """E (3, 4): the friction pyramid's edge directions (t1, t2, n), on the cone (slope mu)."""
    return np.array([[mu, -mu, 0.0, 0.0], [0.0, 0.0, mu, -mu], [1.0, 1.0, 1.0, 1.0]])


@dataclass(frozen=True)
class Frame:
    """Named views of one frame's column of symbols (or numbers)."""

    z: ca.SX
    E: ca.DM

    @property
    def c(self) -> ca.SX:
        return self.z[C]

    @property
    def angmom(self) -> ca.SX:
        return self.z[L]

    @property
    def theta(self) -> ca.SX:
        return self.z[THETA]

    @property
    def points(self) -> ca.SX:
        """All four points stacked (12,)."""
        return self.z[P[0].start:P[3].stop]

    def beta(self, i: int) -> ca.SX:
        """Pyramid edge weights of point i (4,)."""
        return self.z[B[i]]

    def f(self, i: int) -> ca.SX:
        """Force on point i, floor frame, body weights."""
        return self.E @ self.beta(i)

    def p(self, i: int) -> ca.SX:
        return self.z[P[i]]

    def pad(self, foot: int) -> ca.SX:
        """s of ``foot``'s toe (0 left, 1 right)."""
        return self.z[PAD.start + foot]

    def sole(self, foot: int) -> ca.SX:
        """m of ``foot`` (0 left, 1 right)."""
        return self.z[SOLE.start + foot]


def bounds(contacts: np.ndarray, config: DynamicsConfig, support: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    """(lbx, ubx), each (N_Z, T), for a schedule ``contacts`` (T, 4) on supports ``support`` (T, 4) heights
    above the floor (default: all on the floor)."""
    T = len(contacts)
    support = np.zeros(contacts.shape) if support is None else support
    lo, hi = np.full((N_Z, T), -np.inf), np.full((N_Z, T), np.inf)
    for i in range(4):
        on = contacts[:, i]
        lo[B[i]] = 0.0
        hi[B[i]] = np.where(on, config.max_force_bw / 4, 0.0)
        h = P[i].start + 2
        lo[h] = np.where(on, support[:, i], 0.0)
        hi[h] = np.where(on, support[:, i], np.inf)
    lo[PAD] = 0.0
    hi[PAD] = contacts[:, 1::2].T if config.toe_pad > 0 else 0.0
    standing = (contacts[:, 0::2] | contacts[:, 1::2]).T if config.sole_half_width > 0 else np.zeros((2, T), bool)
    lo[SOLE], hi[SOLE] = np.where(standing, -np.inf, 0.0), np.where(standing, np.inf, 0.0)
    return lo, hi


def unpack(x: np.ndarray, T: int, mu: float) -> dict[str, np.ndarray]:
    """Arrays of a solution vector: c, L, theta (T, 3); forces_bw (floor frame), points_floor (T, 4, 3); pad,
    sole (T, 2)."""
    z = np.asarray(x).reshape(T, N_Z)
    beta = np.stack([z[:, B[i]] for i in range(4)], axis=1)  # (T, 4, 4)
    return {"c": z[:, C], "L": z[:, L], "theta": z[:, THETA], "forces_bw": beta @ edges(mu).T,
            "points_floor": np.stack([z[:, P[i]] for i in range(4)], axis=1), "pad": z[:, PAD],
            "sole": z[:, SOLE]}


def pack(c: np.ndarray, angmom: np.ndarray, theta: np.ndarray, normal_bw: np.ndarray, points_floor: np.ndarray,
         pad: np.ndarray, sole: np.ndarray) -> np.ndarray:
    """A solution vector (T * N_Z,) from trajectories, with normal forces (T, 4) spread evenly over
    the pyramid edges (no tangential force), the toes' s and the feet's m (T, 2) each."""
    T = len(c)
    beta = np.repeat(normal_bw[..., None] / 4, 4, axis=2)
    z = np.concatenate([c, angmom, theta, beta.reshape(T, 16), points_floor.reshape(T, 12), pad, sole], axis=1)
    return z.ravel()
