"""The ground plane: a point and an upward unit normal, and a robust default estimate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import Motion
from .skeletons import CONTACT_POINTS


@dataclass(frozen=True)
class Floor:
    """Plane {x : n . (x - p) = 0} with n the upward unit normal."""

    normal: np.ndarray
    point: np.ndarray
    method: str = "given"

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height above the floor of points (..., 3)."""
        return (np.asarray(points) - self.point) @ self.normal

    def speed_along(self, points: np.ndarray, fps: float) -> np.ndarray:
        """Speed parallel to the floor, |v - (v . n) n|, central differences along axis 0: (T, ..., 3) -> (T, ...)."""
        v = np.gradient(np.asarray(points), axis=0) * fps
        return np.linalg.norm(v - (v @ self.normal)[..., None] * self.normal, axis=-1)

    def tilt_deg(self) -> float:
        return float(np.degrees(np.arccos(np.clip(self.normal[2], -1.0, 1.0))))

    def to_dict(self) -> dict:
        return {"normal": self.normal.tolist(), "point": self.point.tolist(), "method": self.method,
                "tilt_deg": self.tilt_deg()}

    @staticmethod
    def horizontal(height: float = 0.0) -> Floor:
        return Floor(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, height]), "horizontal")


def fit_plane(points: np.ndarray, min_extent_m: float = 0.5, iters: int = 20, huber_m: float = 0.01
              ) -> tuple[np.ndarray, np.ndarray]:
    """Huber IRLS fit of a plane to points (N, 3); returns (upward unit normal, a point on it).

    In the principal axes (u, v) of the points' horizontal spread the model is z = a u + b v + c;
    a slope is only fitted along an axis whose 5-95 % extent reaches ``min_extent_m``: across a
    walk (feet 0.2 m apart) the tilt would fit left/right marker height differences, not the floor.
    """
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    _, _, axes = np.linalg.svd(xy, full_matrices=False)
    uv = xy @ axes.T
    extent = np.percentile(uv, 95, axis=0) - np.percentile(uv, 5, axis=0)
    cols = [uv[:, i] for i in range(2) if extent[i] >= min_extent_m]
    A = np.column_stack([*cols, np.ones(len(points))])
    w = np.ones(len(points))
    for _ in range(iters):
        sw = np.sqrt(w)
        coef, *_ = np.linalg.lstsq(A * sw[:, None], points[:, 2] * sw, rcond=None)
        r = np.abs(points[:, 2] - A @ coef)
        w = np.where(r <= huber_m, 1.0, huber_m / np.maximum(r, 1e-12))
    slopes = np.zeros(2)
    slopes[[i for i in range(2) if extent[i] >= min_extent_m]] = coef[:-1]
    grad = slopes @ axes  # dz/dx, dz/dy
    normal = np.array([-grad[0], -grad[1], 1.0])
    normal /= np.linalg.norm(normal)
    centre = points.mean(axis=0)
    centre[2] = coef[-1]
    return normal, centre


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
    if np.degrees(np.arccos(normal[2])) <= max_tilt_deg:
        return Floor(normal, point, "huber plane on low foot points")
    return Floor(np.array([0.0, 0.0, 1.0]), np.array([*cand[:, :2].mean(axis=0), np.median(cand[:, 2])]),
                 "horizontal at median low foot point")
