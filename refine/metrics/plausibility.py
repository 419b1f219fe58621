"""Foot plausibility against the floor (DESIGN 3.4): penetration, float, skate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..floor import Floor
from ..validate import check_numbers


@dataclass(frozen=True)
class Thresholds:
    """Metric thresholds, metres and metres per second."""

    penetration_m: float = 0.02
    float_m: float = 0.03
    skate_speed_mps: float = 0.10
    near_floor_m: float = 0.05
    friction_mu: float = 0.7

    def __post_init__(self) -> None:
        check_numbers(self, "thresholds")


def foot_metrics(points: np.ndarray, fps: float, floor: Floor, feet_contact: np.ndarray,
                 th: Thresholds | None = None) -> dict[str, float]:
    """points (T, 4, 3) for l_heel, l_toe, r_heel, r_toe; feet_contact (T, 2) [left, right].

    penetration_pct: % of point-frames more than ``penetration_m`` below the floor (and the max depth);
    float_pct: % of contact foot-frames whose lowest point is more than ``float_m`` above its support (the
    floor, or a raised level of it that the point is on: :meth:`Floor.support`);
    skate_pct: % of contact foot-frames where both points move faster than ``skate_speed_mps``;
    skate_near_floor_pct: % of point-frames within ``near_floor_m`` of their support moving that fast
    (needs no contact labels).
    """
    th = th or Thresholds()
    depth = floor.height(points)
    h = floor.above_support(depth)  # Floor.clearance, from the heights at hand
    speed = floor.speed_along(points, fps)
    by_foot_h = np.stack([h[:, :2].min(axis=1), h[:, 2:].min(axis=1)], axis=1)
    by_foot_v = np.stack([speed[:, :2].min(axis=1), speed[:, 2:].min(axis=1)], axis=1)
    n_contact = int(feet_contact.sum())
    near = h < th.near_floor_m
    out = {
        "penetration_pct": float(100 * np.mean(depth < -th.penetration_m)),
        "penetration_max_mm": float(1000 * max(0.0, -depth.min())),
        "float_pct": float(100 * np.mean(by_foot_h[feet_contact] > th.float_m)) if n_contact else float("nan"),
        "skate_pct": (float(100 * np.mean(by_foot_v[feet_contact] > th.skate_speed_mps))
                      if n_contact else float("nan")),
        "skate_near_floor_pct": float(100 * np.mean(speed[near] > th.skate_speed_mps)) if near.any() else 0.0,
        "contact_foot_frames": n_contact,
    }
    return out
