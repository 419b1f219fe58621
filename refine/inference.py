"""Inferring what a file does not say: units, the up axis, the input-to-world rotation, and whether
its global path can be trusted.

Units: body height estimated from leg segments (:func:`refine.motion.estimate_height`) must be a
human height, ``MIN_HEIGHT_M``..``MAX_HEIGHT_M``, in exactly one candidate unit. Up: the signed axis
along which (upper body - feet) is largest, consistently over frames: the mean unit body axis must
be >= 0.5 along it and 1.5x any other axis, and 60 % of frames must point within 60 degrees of it
(a cartwheel passes; a person lying down does not). Anything not confident is an
:class:`InputError` that names the flag to pass.

Path: on the ground a foot stops while it bears weight, so in the input's own frame the slower foot is at
rest for a good part of any clip. :func:`still_foot_speed` is that foot's speed in its stillest frames; when
it is above ``MAX_STILL_FOOT_SPEED`` the path is not the body's (an estimator's depth drift) and the loader
drops it, as for root-relative input. A treadmill in the lab frame is not reliably caught this way (the swing
foot stops for an instant as it turns); such input wants ``--global-path drop``.
"""

from __future__ import annotations

import logging

import numpy as np

from .errors import InputError
from .signal import lowpass
from .skeletons import CANONICAL_JOINTS, CONTACT_POINTS

log = logging.getLogger(__name__)

UNITS: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    # The cgspeed BVH conversion of the CMU database scales inches by 1/0.45 (bvh11, mocap.cs.cmu.edu).
    "cmu": 0.0254 / 0.45,
}
MIN_HEIGHT_M, MAX_HEIGHT_M = 1.0, 2.4
# Slowest-foot speed above which a global path is dropped, body heights per second (0.6 m/s at 1.7 m).
# Measured on ../shared/data (world and cam inputs): <= 0.19 on every clean, mocap and noisy clip (running and
# a dash included); 0.60 on forceplate_noisy/opencap_s4_walking1__world, whose stance heel moves at 2-3 m/s.
MAX_STILL_FOOT_SPEED = 0.35
STILL_QUANTILE = 0.05  # "stillest frames": the 5 % quantile over frames
STILL_CUTOFF_HZ = 8.0  # low-pass of the foot points before differencing, so noise does not read as motion
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


def unit_scale(units: str | float) -> float:
    """Metres per input unit for a unit name (``m``, ``cm``, ``mm``, ``inch``, ``cmu``) or a number."""
    if isinstance(units, (int, float)) or str(units).replace(".", "", 1).isdigit():
        scale = float(units)
        if not (np.isfinite(scale) and scale > 0):
            raise InputError(f"--units must be positive, got {units!r}")
        return scale
    key = str(units).lower().strip()
    key = {"meter": "m", "meters": "m", "metre": "m", "metres": "m", "millimeters": "mm",
           "millimetres": "mm", "centimeters": "cm", "centimetres": "cm", "in": "inch",
           "inches": "inch"}.get(key, key)  # fmt: skip
    if key not in UNITS:
        raise InputError(f"unknown units {units!r}; use one of {', '.join(UNITS)} or metres per unit")
    return UNITS[key]


def infer_units(height_in_file_units: float) -> str:
    """The one unit in which the body height is human; else an error naming ``--units``."""
    if not np.isfinite(height_in_file_units) or height_in_file_units <= 0:
        raise InputError("cannot estimate body height (hips, knees and ankles needed) to infer units; pass --units")
    fits = [u for u, s in UNITS.items() if MIN_HEIGHT_M <= height_in_file_units * s <= MAX_HEIGHT_M]
    if len(fits) != 1:
        guesses = ", ".join(f"{height_in_file_units * s:.3g} m in {u}" for u, s in UNITS.items())
        raise InputError(f"cannot infer units from a body height of {height_in_file_units:.4g} file units "
                         f"({guesses}); pass --units: a unit's name, or metres per file unit for a scale of "
                         f"your own (a normalised estimate: --units {1.7 / height_in_file_units:.3g} makes this body "
                         f"1.7 m tall)")
    log.info("units inferred from body height: %s (height %.2f m)", fits[0], height_in_file_units * UNITS[fits[0]])
    return fits[0]


def check_height(height_file_units: float, scale: float, units_label: str) -> None:
    """Reject a unit choice that makes the body inhuman (e.g. mm data declared as metres)."""
    height_m = height_file_units * scale
    if 0.5 * MIN_HEIGHT_M <= height_m <= 1.25 * MAX_HEIGHT_M:
        return
    fits = [u for u, s in UNITS.items() if MIN_HEIGHT_M <= height_file_units * s <= MAX_HEIGHT_M]
    hint = f"; the data look like {fits[0]}: pass --units {fits[0]}" if len(fits) == 1 else "; pass --units"
    raise InputError(f"with units {units_label!r} the body would be {height_m:.4g} m tall{hint}")


def rotation_to_z_up(up: str) -> np.ndarray:
    """Proper rotation R (3, 3) with R @ up_axis = +Z, keeping +X where X is not the up axis.

    '+y' gives (x, y, z) -> (x, -z, y); '-y' (camera, y down) gives (x, y, z) -> (x, z, -y).
    """
    if up not in AXES:
        raise InputError(f"--up must be one of {', '.join(AXES)}, got {up!r}")
    axis = "xyz".index(up[1])
    z = np.zeros(3)
    z[axis] = 1.0 if up[0] == "+" else -1.0
    x = np.array([1.0, 0.0, 0.0]) if axis != 0 else np.array([0.0, 1.0, 0.0])
    y = np.cross(z, x)
    return np.stack([x, y, z])


def normalize_up(up: str) -> str:
    up = up.lower().strip()
    return up if up in AXES else ("+" + up if up in ("x", "y", "z") else up)


def infer_up(joints: np.ndarray, present: np.ndarray) -> str:
    """Signed axis of (upper body - feet), required to hold in most frames.

    ``joints`` (T, 19, 3) canonical, in the input axes; ``present`` (19,) which joints exist.
    """
    idx = {n: i for i, n in enumerate(CANONICAL_JOINTS)}
    upper = [idx[n] for n in ("head", "neck", "l_shoulder", "r_shoulder") if present[idx[n]]]
    if not upper:
        upper = [idx[n] for n in ("l_hip", "r_hip")]
    feet = [idx[n] for n in ("l_ankle", "r_ankle", "l_heel", "r_heel", "l_toe", "r_toe") if present[idx[n]]]
    v = np.nanmean(joints[:, upper], axis=1) - np.nanmean(joints[:, feet], axis=1)
    v = v[np.all(np.isfinite(v), axis=1)]
    if len(v) == 0:
        raise InputError("cannot infer the up axis (no frame with both upper body and feet); pass --up")
    unit = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    mean = unit.mean(axis=0)
    axis = int(np.argmax(np.abs(mean)))
    sign = 1.0 if mean[axis] > 0 else -1.0
    agree = float(np.mean(unit[:, axis] * sign > 0.5))
    second = np.sort(np.abs(mean))[-2]
    if abs(mean[axis]) < 0.5 or abs(mean[axis]) < 1.5 * second or agree < 0.6:
        raise InputError(f"cannot tell which axis is up (body axis mean direction {np.round(mean, 2).tolist()}, "
                         f"{agree:.0%} of frames agree); pass --up (one of {', '.join(AXES)})")
    up = ("+" if sign > 0 else "-") + "xyz"[axis]
    log.info("up axis inferred: %s (%.0f%% of frames agree)", up, 100 * agree)
    return up


def still_foot_speed(joints: np.ndarray, fps: float) -> float:
    """Speed of the feet in their stillest frames, in the joints' units per second.

    For each foot the slower of heel and toe per frame (positions low-passed at ``STILL_CUTOFF_HZ``), its
    ``STILL_QUANTILE`` quantile over frames, and the smaller of the two feet. ``joints`` (T, 19, 3) canonical.
    """
    pts = lowpass(joints[:, [CANONICAL_JOINTS.index(n) for n in CONTACT_POINTS]], fps, STILL_CUTOFF_HZ)
    speed = np.linalg.norm(np.gradient(pts, axis=0), axis=-1) * fps  # (T, 4)
    feet = np.stack([speed[:, :2].min(axis=1), speed[:, 2:].min(axis=1)], axis=1)
    return float(np.min(np.nanquantile(feet, STILL_QUANTILE, axis=0)))
