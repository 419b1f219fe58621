"""The articulated body of the kinematic fit: a tree of rigid bones of constant, left/right
symmetric lengths, posed by a root position and one direction per bone.

Joint positions follow the tree: x_child = x_parent + L_b * d_b / |d_b|, except the hips, which sit
at pelvis +- (W/2) h/|h| on one shared hip axis h (the pelvis is the mid-hip point, as the canonical
names define it). Each bone's direction is free, so lengths are constant and symmetric by
construction; |d_b| is a gauge, held near 1 by a weak term. Unrolled, the positions are linear in the
root and the unit directions:
x_tj = sum_k lever_jk u_tk with u_t = (root, h/|h|, d_1/|d_1|, ...) (see :meth:`Skeleton.lever`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..skeletons import CANONICAL_JOINTS

# bone -> (parent joint, child joint); the hip axis is handled separately
CHAIN: tuple[tuple[str, str], ...] = (
    ("l_hip", "l_knee"), ("r_hip", "r_knee"), ("l_knee", "l_ankle"), ("r_knee", "r_ankle"),
    ("l_ankle", "l_heel"), ("r_ankle", "r_heel"), ("l_ankle", "l_toe"), ("r_ankle", "r_toe"),
    ("pelvis", "neck"), ("neck", "head"), ("neck", "l_shoulder"), ("neck", "r_shoulder"),
    ("l_shoulder", "l_elbow"), ("r_shoulder", "r_elbow"), ("l_elbow", "l_wrist"), ("r_elbow", "r_wrist"),
)  # fmt: skip
N_DIRS = 1 + len(CHAIN)  # hip axis + bones
N_VARS = 3 + 3 * N_DIRS  # per frame: root + directions
IDX = {n: i for i, n in enumerate(CANONICAL_JOINTS)}


def _side_free(name: str) -> str:
    return name[2:] if name[:2] in ("l_", "r_") else name


def _below(joint: str) -> list[int]:
    """The joint and every joint below it in the tree."""
    out = [IDX[joint]]
    for p, c in CHAIN:
        if p == joint:
            out += _below(c)
    return out


def unit_directions(q: np.ndarray) -> np.ndarray:
    """u (T, 1 + N_DIRS, 3): the root, then each direction of ``q`` scaled to unit length."""
    d = q[:, 3:].reshape(len(q), N_DIRS, 3)
    return np.concatenate([q[:, None, :3], d / np.linalg.norm(d, axis=2, keepdims=True)], axis=1)


@dataclass(frozen=True)
class Skeleton:
    """Bone lengths (metres) keyed like ``'knee-ankle'`` (side-free, so symmetric), plus the hip width."""

    lengths: dict[str, float]
    hip_width: float

    @staticmethod
    def from_joints(joints: np.ndarray) -> Skeleton:
        """Bone lengths from the distances d_t of each bone's joints over frames, noise removed, averaged over
        left and right (canonical joint order).

        Noise e (per-axis spread s) on a bone L u moves d = |L u + e| by e's component along u, spread s, and
        lengthens it by |e_perp|^2 / 2L, s^2 / L on average: noise makes short bones long (15 mm of noise, a
        6 cm heel bone +26 %). With m the median of d and s from its median absolute deviation,
        m = L + s^2 / L gives L = (m + sqrt(m^2 - 4 s^2)) / 2 (m / 2 where the spread is too large for that).
        A rigid bone measured cleanly has s ~ 0 and keeps its median.
        """
        def med(a: str, b: str) -> float:
            d = np.linalg.norm(joints[:, IDX[a]] - joints[:, IDX[b]], axis=1)
            d = d[np.isfinite(d)]
            m = float(np.median(d))
            s = 1.4826 * float(np.median(np.abs(d - m)))  # the normal spread that has this median deviation
            disc = m * m - 4 * s * s
            return (m + np.sqrt(disc)) / 2 if disc > 0 else m / 2

        lengths: dict[str, list[float]] = {}
        for parent, child in CHAIN:
            lengths.setdefault(f"{_side_free(parent)}-{_side_free(child)}", []).append(med(parent, child))
        return Skeleton({k: float(np.mean(v)) for k, v in lengths.items()}, med("l_hip", "r_hip"))

    def bone_length(self, parent: str, child: str) -> float:
        return self.lengths[f"{_side_free(parent)}-{_side_free(child)}"]

    def lever(self) -> np.ndarray:
        """(19, 1 + N_DIRS): x_tj = sum_k lever_jk u_tk. Column 0 (the root) is all ones; the hip axis
        moves the left leg by +W/2 and the right leg by -W/2; bone k moves the joints below its child by L_k."""
        lev = np.zeros((len(CANONICAL_JOINTS), 1 + N_DIRS))
        lev[:, 0] = 1.0
        lev[_below("l_hip"), 1] = 0.5 * self.hip_width
        lev[_below("r_hip"), 1] = -0.5 * self.hip_width
        for k, (p, c) in enumerate(CHAIN, start=2):
            lev[_below(c), k] = self.bone_length(p, c)
        return lev

    def initial_params(self, joints: np.ndarray) -> np.ndarray:
        """Parameters (T, N_VARS) whose pose points each bone along the input's bone."""
        T = len(joints)
        q = np.zeros((T, N_VARS))
        q[:, :3] = joints[:, IDX["pelvis"]]
        dirs = [joints[:, IDX["l_hip"]] - joints[:, IDX["r_hip"]]]
        dirs += [joints[:, IDX[c]] - joints[:, IDX[p]] for p, c in CHAIN]
        for k, d in enumerate(dirs):
            n = np.linalg.norm(d, axis=1, keepdims=True)
            q[:, 3 + 3 * k: 6 + 3 * k] = d / np.where(n > 1e-9, n, 1.0)
        return q

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int, float, np.ndarray, np.ndarray]]]:
        """Joint positions (T, 19, 3) and, per direction k, (k, child joint, length, d (T, 3), |d| (T, 1));
        the hip axis (k = 0) has child -1 and length W/2."""
        x = self.lever() @ unit_directions(q)
        parts = [(0, -1, 0.5 * self.hip_width)] + [(k, IDX[c], self.bone_length(p, c))
                                                      for k, (p, c) in enumerate(CHAIN, start=1)]
        return x, [(k, c, L, d, np.linalg.norm(d, axis=1, keepdims=True))
                   for (k, c, L), d in zip(parts, np.split(q[:, 3:], N_DIRS, axis=1), strict=True)]
