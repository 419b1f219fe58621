"""The ground plane: a point and an upward unit normal, raised levels parallel to it (a box, a step), and
robust estimates."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import Motion
from .signal import lowpass
from .skeletons import CONTACT_POINTS

LEVEL_TOLERANCE_M = 0.05  # a point this far below a level may still stand on it (noise, a sinking fit)
PRIOR_MAX_TILT_DEG = 4.0  # the most a prior may tilt a floor across a walk (an estimate's up is off by a few)


def tilt_from_up_deg(normal: np.ndarray) -> float:
    """Angle of a normal (3,), any length, from +Z in degrees: atan2(|n x e_z|, n . e_z), exact near 0 (where
    arccos of n_z / |n| loses half its digits)."""
    return float(np.degrees(np.arctan2(np.hypot(normal[0], normal[1]), normal[2])))


@dataclass(frozen=True)
class Floor:
    """Plane {x : n . (x - p) = 0} with n the upward unit normal, and ``levels``: the heights (m, along n) of
    raised supports parallel to it (the top of a box a drop jump starts from, a step), highest last."""

    normal: np.ndarray
    point: np.ndarray
    method: str = "given"
    levels: tuple[float, ...] = ()

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height above the floor of points (..., 3)."""
        return (np.asarray(points) - self.point) @ self.normal

    def support(self, heights: np.ndarray) -> np.ndarray:
        """The height of the support under each of ``heights`` (above the floor): the highest level at most
        ``LEVEL_TOLERANCE_M`` above it, else the floor (0)."""
        h = np.asarray(heights, dtype=float)
        out = np.zeros(h.shape)
        for level in self.levels:  # ascending: a higher level that qualifies overrides a lower one
            out = np.where(h >= level - LEVEL_TOLERANCE_M, level, out)
        return out

    def support_under(self, points: np.ndarray) -> np.ndarray:
        """The height above the floor of the support under each of points (..., 3) (:meth:`support`)."""
        return self.support(self.height(points))

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed height of points (..., 3) above the support under each (:meth:`support`)."""
        return self.above_support(self.height(points))

    def above_support(self, heights: np.ndarray) -> np.ndarray:
        """Heights above the floor -> heights above the support under each (:meth:`support`)."""
        return heights - self.support(heights)

    def z_at(self, xy: np.ndarray) -> np.ndarray:
        """The floor plane's z at horizontal positions xy (..., 2)."""
        return self.point[2] - ((np.asarray(xy) - self.point[:2]) @ self.normal[:2]) / self.normal[2]

    def speed_along(self, points: np.ndarray, fps: float) -> np.ndarray:
        """Speed parallel to the floor, |v - (v . n) n|, central differences along axis 0: (T, ..., 3) -> (T, ...)."""
        v = np.gradient(np.asarray(points), axis=0) * fps
        return np.linalg.norm(v - (v @ self.normal)[..., None] * self.normal, axis=-1)

    def tilt_deg(self) -> float:
        return tilt_from_up_deg(self.normal)

    def to_dict(self) -> dict:
        return {"normal": self.normal.tolist(), "point": self.point.tolist(), "method": self.method,
                "tilt_deg": self.tilt_deg(), "levels_m": list(self.levels)}

    @staticmethod
    def horizontal(height: float = 0.0) -> Floor:
        return Floor(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, height]), "horizontal")


def fit_plane(points: np.ndarray, min_extent_m: float = 0.5, iters: int = 20, huber_m: float = 0.01,
              groups: np.ndarray | None = None, prior_up: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Huber IRLS fit of a plane to points (N, 3); returns (upward unit normal, a point on it).

    In the principal axes (u, v) of the points' horizontal spread the model is z = a u + b v + c;
    a slope is only fitted along an axis whose 5-95 % extent reaches ``min_extent_m``: across a
    walk (feet 0.2 m apart) the tilt would fit left/right marker height differences, not the floor.
    Along an axis they do not span (across a walk; both where the feet stay in place), the slope is that of the
    plane normal to ``prior_up`` (clipped to ``PRIOR_MAX_TILT_DEG``; level without one): the feet cannot show it.
    With ``groups`` (N,) of labels 0..K-1, parallel planes: one slope, one offset c_k per group; the point
    returned is on group 0's plane. The offsets absorb the differences between groups, so a slope is then
    fitted only along an axis that one group alone spans by ``min_extent_m`` (a foot standing on a box is
    not a floor's slope).
    """
    groups = np.zeros(len(points), int) if groups is None else np.asarray(groups)
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    _, _, axes = np.linalg.svd(xy, full_matrices=False)
    uv = xy @ axes.T
    extent = np.max([np.percentile(uv[groups == k], 95, axis=0) - np.percentile(uv[groups == k], 5, axis=0)
                     for k in range(groups.max() + 1)], axis=0)
    fitted = extent >= min_extent_m
    slopes = np.zeros(2)
    if prior_up is not None and not fitted.all():
        limit = np.tan(np.radians(PRIOR_MAX_TILT_DEG))
        slopes[~fitted] = np.clip(axes[~fitted] @ (-prior_up[:2] / prior_up[2]), -limit, limit)  # dz/d(across)
    z = points[:, 2] - uv @ slopes
    A = np.column_stack([*(uv[:, i] for i in np.flatnonzero(fitted)), np.eye(groups.max() + 1)[groups]])
    w = np.ones(len(points))
    for _ in range(iters):
        sw = np.sqrt(w)
        coef, *_ = np.linalg.lstsq(A * sw[:, None], z * sw, rcond=None)
        r = np.abs(z - A @ coef)
        w = np.where(r <= huber_m, 1.0, huber_m / np.maximum(r, 1e-12))
    n_fit = int(fitted.sum())
    slopes[fitted] = coef[:n_fit]
    grad = slopes @ axes  # dz/dx, dz/dy
    normal = np.array([-grad[0], -grad[1], 1.0])
    normal /= np.linalg.norm(normal)
    centre = points.mean(axis=0)
    centre[2] = coef[n_fit]
    return normal, centre


def fit_floor(points: np.ndarray, max_tilt_deg: float = 5.0, gap_m: float = 0.10, min_share: float = 0.05,
              prior_up: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    """The floor under contact points (N, 3), and the raised levels some of them stand on: (normal, point,
    levels).

    One plane (:func:`fit_plane`) when it tilts at most ``max_tilt_deg``: capture floors are level to a few
    degrees. A steeper fit means the contacts are on more than one level (a plane through a box top and the
    floor in front of it). Then their heights along +Z, sorted, split where consecutive ones are more than
    ``gap_m`` apart; groups holding fewer than ``min_share`` of the points are left out (their labels will
    not fit any level and are dropped); the rest get parallel planes (one slope, one offset each). The
    lowest is the floor, the others its levels (heights along the normal). Where no split is found the
    single plane stands. ``prior_up``: the floor's up along directions the points do not span (:func:`fit_plane`).
    """
    normal, point = fit_plane(points, prior_up=prior_up)
    if tilt_from_up_deg(normal) <= max_tilt_deg:
        return normal, point, ()
    order = np.argsort(points[:, 2])
    group = np.zeros(len(points), int)
    group[order] = np.concatenate([[0], np.cumsum(np.diff(points[order, 2]) > gap_m)])
    sizes = np.bincount(group)
    kept = np.flatnonzero(sizes >= min_share * len(points))
    if len(kept) < 2:
        return normal, point, ()
    use = np.isin(group, kept)
    labels = np.searchsorted(kept, group[use])  # 0 = the lowest group kept
    normal, point = fit_plane(points[use], groups=labels, prior_up=prior_up)
    heights = (points[use] - point) @ normal
    levels = tuple(float(np.median(heights[labels == k])) for k in range(1, len(kept)))
    return normal, point, levels


def statics_up(com: np.ndarray, points: np.ndarray, labels: np.ndarray, fps: float, min_single: float = 0.1,
               quiet_speed_mps: float = 0.1, min_quiet_s: float = 0.2) -> np.ndarray:
    """Gravity's up as statics see it: the COM stands above its support.

    u = mean(c_t) - mean over the feet of each foot's mean heel-toe midpoint, over frames with a foot down
    (``points`` (T, 4, 3) and ``labels`` (T, 4) for ``CONTACT_POINTS``), normalised. Two kinds of frames show it:
    - quiet double stance, both feet down and the COM (low-passed at 2 Hz) slower than ``quiet_speed_mps``, for at
      least ``min_quiet_s`` in all: static equilibrium puts the COM over the centre of pressure, between the feet
      (after the kinematic fit, u from the noisy squats' quiet frames is 0.8-1.1 degrees from the truth's up, from
      the world-frame drop jump's, standing on its box and after landing, 1.1: the pressure is not quite under the
      heel-toe midpoints);
    - else a motion that steps, each foot alone down in at least ``min_single`` of the frames (walks and runs:
      0.31-0.45 on ../shared/data), over all its supported frames: the feet share the load, so the centre of
      pressure averages to the middle between them. On ../shared/data/forceplate walks and runs u is within 0.8
      degrees of +Z across the walk (0.9-1.0 on two noisy ones); along it the heel-to-toe roll biases it by up to
      7 degrees, so only the part across is for use.
    Level (+Z) otherwise."""
    mid = 0.5 * (points[:, 0::2] + points[:, 1::2])  # (T, 2, 3): heel-toe midpoints of the left and right foot
    down = np.stack([labels[:, :2].any(axis=1), labels[:, 2:].any(axis=1)], axis=1)  # (T, 2)
    speed = np.linalg.norm(np.gradient(lowpass(com, fps, 2.0), axis=0), axis=1) * fps
    quiet = down.all(axis=1) & (speed < quiet_speed_mps)
    alone = down & (down.sum(axis=1) == 1)[:, None]
    if quiet.sum() >= max(min_quiet_s * fps, 3):
        down = down & quiet[:, None]
    elif alone.mean(axis=0).min() < min_single:
        return np.array([0.0, 0.0, 1.0])
    support = 0.5 * (mid[down[:, 0], 0].mean(axis=0) + mid[down[:, 1], 1].mean(axis=0))
    u = com[down.any(axis=1)].mean(axis=0) - support
    return u / np.linalg.norm(u)


def estimate_floor(motion: Motion, contacts: np.ndarray | None = None, max_tilt_deg: float = 10.0) -> Floor:
    """Robust default floor from the feet (used when no stage has fitted one).

    Candidates: the lower of heel and toe of each foot per frame, in frames where that foot is in
    contact (``contacts`` (T, 4) for ``CONTACT_POINTS`` if given), else the 20 % lowest of them.
    A Huber plane fit follows (:func:`fit_plane`: tilt only along directions the feet cover); when
    the fit tilts more than ``max_tilt_deg`` the floor is horizontal at the median candidate height.
    """
    pts = motion.select(CONTACT_POINTS)  # (T, 4, 3)
    cand = []
    for foot in (slice(0, 2), slice(2, 4)):
        p = pts[:, foot]
        low = p[np.arange(len(p)), np.argmin(p[:, :, 2], axis=1)]
        mask = contacts[:, foot].any(axis=1) if contacts is not None else low[:, 2] <= np.quantile(low[:, 2], 0.2)
        cand.append(low[mask])
    cand = np.concatenate(cand)
    if len(cand) < 3:
        return Floor.horizontal(float(np.min(pts[..., 2])))
    normal, point = fit_plane(cand)
    if tilt_from_up_deg(normal) <= max_tilt_deg:
        return Floor(normal, point, "huber plane on low foot points")
    return Floor(np.array([0.0, 0.0, 1.0]), np.array([*cand[:, :2].mean(axis=0), np.median(cand[:, 2])]),
                 "horizontal at median low foot point")
