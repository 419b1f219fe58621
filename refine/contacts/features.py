"""Per-frame features of the four foot points, scale-free and frame-free.

Every length is divided by the leg length L (thigh + shank, medians over frames) and every time
is in seconds, so the features do not change with units, body size or fps; heights are measured
along +Z (the loader's up) and speeds horizontally, so they do not change with a rotation about the
up axis or a translation.

Signals per point p (positions low-passed at ``cutoff_hz``, zero lag):

- a_body_z: vertical acceleration of the pelvis (low-passed at ``body_cutoff_hz``) / g, shared by the
           four points: -1 in flight, whatever the feet seem to do (0 in root-relative input)
- h_plane: height above the provisional floor (robust plane through low foot points) / L
- h_low:   height above the rolling low of all four points (5th percentile over +-``low_window_s``) / L;
           follows the floor relative to the pelvis in root-relative input
- v_h, v_z: horizontal speed and vertical velocity / (L/s)
- a_h:     horizontal acceleration magnitude / (L/s^2): a planted foot in root-relative input moves
           at the body's (near-constant) speed, a swinging one accelerates
- dv_other: horizontal speed relative to the other foot's matching point / (L/s)
- dv_ground: horizontal speed relative to the "ground velocity", the running median (+-``ground_window_s``)
           of the velocity of the lowest point: ~0 for a planted foot in world input (ground still),
           in root-relative input (ground moves at minus the body's speed) and under depth creep
- h_mate:  the other point of the same foot (heel <-> toe), h_low
- dv_rel:  dv_ground / (body speed over the ground + 0.5 L/s), body speed |v_pelvis - ground velocity|: a
           foot lands at a speed that grows with the body's (a running foot is still decelerating on the
           floor), so this ratio carries what walking teaches over to running

Each signal is expanded in soft bins (Gaussian radial basis over a fixed range), so the linear
model can draw non-linear boundaries, and sampled at time offsets (``offsets_s``) for context;
with image keypoints from a static camera (MediaPipe, ``image_joints``), :func:`image_signals` too;
the window minimum of h_low and maximum of log v_h over +-``window_s`` are added too, and 2-D soft
bins of the pairs in :data:`PAIRS` (a planted foot is low *and* still).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, median_filter, minimum_filter1d, percentile_filter

from ..errors import InputError
from ..floor import estimate_floor
from ..motion import Motion
from ..signal import lowpass
from ..skeletons import CONTACT_POINTS

GRAVITY = 9.81
MATE = (1, 0, 3, 2)  # heel <-> toe of the same foot
OTHER = (2, 3, 0, 1)  # same point of the other foot


@dataclass(frozen=True)
class FeatureConfig:
    """Feature extraction settings (seconds, Hz; ranges in units of L and L/s)."""

    cutoff_hz: float = 8.0
    low_window_s: float = 0.5
    ground_window_s: float = 0.3
    body_cutoff_hz: float = 4.0
    window_s: float = 0.25
    offsets_s: tuple[float, ...] = (-0.2, -0.1, -0.05, -0.02, 0.0, 0.02, 0.05, 0.1, 0.2)
    n_bins: int = 8
    n_pair_bins: int = 6


# signal name -> (transform, lo, hi) range of its soft bins
BIN_RANGES: dict[str, tuple[float, float]] = {
    "a_body_z": (-1.2, 1.2),
    "h_plane": (-0.05, 0.35),
    "h_low": (0.0, 0.35),
    "log_v_h": (np.log(0.02), np.log(6.0)),
    "v_z": (-1.5, 1.5),
    "log_a_h": (np.log(0.2), np.log(60.0)),
    "log_dv_other": (np.log(0.02), np.log(6.0)),
    "log_dv_ground": (np.log(0.02), np.log(6.0)),
    "h_mate": (0.0, 0.35),
    "log_dv_rel": (np.log(0.02), np.log(4.0)),
}


IMAGE_BIN_RANGES: dict[str, tuple[float, float]] = {
    "img_h": (0.0, 0.35),
    "log_img_v": (np.log(0.02), np.log(6.0)),
    "log_img_dv_ground": (np.log(0.02), np.log(6.0)),
}

# signal pairs whose joint value matters (a planted foot is low *and* still): 2-D soft bins at offset 0
PAIRS = (("h_low", "log_dv_ground"), ("h_low", "log_v_h"), ("h_low", "log_a_h"))


def leg_length(motion: Motion) -> float:
    names = motion.joint_names
    if not all(f"{s}_{j}" in names for s in "lr" for j in ("hip", "knee", "ankle")):
        raise InputError("contact detection needs hips, knees and ankles")
    seg = [np.median(np.linalg.norm(motion[f"{s}_{a}"] - motion[f"{s}_{b}"], axis=1))
           for s in "lr" for a, b in (("hip", "knee"), ("knee", "ankle"))]
    return float(np.sum(seg) / 2)


def point_signals(motion: Motion, config: FeatureConfig = FeatureConfig()) -> dict[str, np.ndarray]:
    """The raw per-point signals (T, 4) named in :data:`BIN_RANGES`, before binning."""
    missing = [n for n in CONTACT_POINTS if n not in motion.joint_names]
    if missing:
        raise InputError(f"contact detection needs the foot points {', '.join(CONTACT_POINTS)}; missing "
                         f"{', '.join(missing)}")
    L = leg_length(motion)
    fps = motion.fps
    pts = lowpass(motion.select(CONTACT_POINTS), fps, config.cutoff_hz) / L  # (T, 4, 3)
    floor = estimate_floor(motion)
    h_plane = floor.height(pts * L) / L
    z = pts[..., 2]
    w = max(3, round(2 * config.low_window_s * fps) | 1)
    low = percentile_filter(z.min(axis=1), 5, size=w, mode="nearest")
    h_low = z - low[:, None]
    vel = np.gradient(pts, axis=0) * fps
    acc = np.gradient(vel, axis=0) * fps
    v_h = np.linalg.norm(vel[..., :2], axis=-1)
    a_h = np.linalg.norm(acc[..., :2], axis=-1)
    dv_other = np.linalg.norm(vel[:, list(OTHER), :2] - vel[..., :2], axis=-1)
    lowest = vel[np.arange(len(z)), np.argmin(z, axis=1), :2]
    g_win = max(3, round(2 * config.ground_window_s * fps) | 1)
    ground = np.stack([median_filter(lowest[:, k], size=g_win, mode="nearest") for k in range(2)], axis=1)
    dv_ground = np.linalg.norm(vel[..., :2] - ground[:, None], axis=-1)
    pelvis = lowpass(motion["pelvis"], fps, config.body_cutoff_hz)
    a_body = np.gradient(np.gradient(pelvis[:, 2], axis=0), axis=0) * fps**2 / GRAVITY
    body = np.linalg.norm(np.gradient(pelvis[:, :2] / L, axis=0) * fps - ground, axis=1)  # L/s over the ground
    return {
        "a_body_z": np.repeat(a_body[:, None], 4, axis=1),
        "h_plane": h_plane,
        "h_low": h_low,
        "log_v_h": np.log(v_h + 0.02),
        "v_z": vel[..., 2],
        "log_a_h": np.log(a_h + 0.2),
        "log_dv_other": np.log(dv_other + 0.02),
        "log_dv_ground": np.log(dv_ground + 0.02),
        "h_mate": h_low[:, list(MATE)],
        "log_dv_rel": np.log(dv_ground / (body[:, None] + 0.5) + 0.02),
    }


def has_image(motion: Motion) -> bool:
    """True when the motion carries finite image keypoints of the legs and feet (e.g. MediaPipe)."""
    img = motion.extras.get("image_joints")
    if img is None:
        return False
    legs = [motion.joint_names.index(n) for n in (*CONTACT_POINTS, "l_hip", "r_hip", "l_knee", "r_knee",
                                                  "l_ankle", "r_ankle")]
    return bool(np.isfinite(img[:, legs]).all())


def image_signals(motion: Motion, config: FeatureConfig = FeatureConfig()) -> dict[str, np.ndarray]:
    """Image-space signals (T, 4) of a static camera's keypoints, in image leg lengths (v points down):
    img_h, height above the rolling lowest foot point; img_v, speed; img_dv_ground, speed relative to
    the running median of the lowest point's velocity. They restore the global cue (a planted foot
    stays put in the image) that root-relative 3-D input has lost."""
    img = motion.extras["image_joints"]
    names = motion.joint_names
    leg = [np.median(np.linalg.norm(img[:, names.index(f"{s}_{a}")] - img[:, names.index(f"{s}_{b}")], axis=1))
           for s in "lr" for a, b in (("hip", "knee"), ("knee", "ankle"))]
    L = max(float(np.sum(leg) / 2), 1e-6)
    fps = motion.fps
    uv = lowpass(img[:, [names.index(n) for n in CONTACT_POINTS]], fps, config.cutoff_hz) / L
    v = uv[..., 1]
    w = max(3, round(2 * config.low_window_s * fps) | 1)
    low = percentile_filter(v.max(axis=1), 95, size=w, mode="nearest")
    vel = np.gradient(uv, axis=0) * fps
    lowest = vel[np.arange(len(v)), np.argmax(v, axis=1)]
    g_win = max(3, round(2 * config.ground_window_s * fps) | 1)
    ground = np.stack([median_filter(lowest[:, k], size=g_win, mode="nearest") for k in range(2)], axis=1)
    return {"img_h": low[:, None] - v,
            "log_img_v": np.log(np.linalg.norm(vel, axis=-1) + 0.02),
            "log_img_dv_ground": np.log(np.linalg.norm(vel - ground[:, None], axis=-1) + 0.02)}


def _bins(x: np.ndarray, lo: float, hi: float, n: int) -> np.ndarray:
    """Soft one-hot (..., n): Gaussian bumps at n centres spanning [lo, hi], width one spacing."""
    centres = np.linspace(lo, hi, n)
    width = (hi - lo) / (n - 1)
    return np.exp(-0.5 * ((np.clip(x, lo - width, hi + width)[..., None] - centres) / width) ** 2)


def _shift(x: np.ndarray, k: int) -> np.ndarray:
    """x[t + k] along axis 0 with edge values held."""
    idx = np.clip(np.arange(len(x)) + k, 0, len(x) - 1)
    return x[idx]


def contact_features(motion: Motion, config: FeatureConfig = FeatureConfig(), use_image: bool = True) -> np.ndarray:
    """Feature tensor (T, 4, F) for ``CONTACT_POINTS``; the last feature is a constant 1. With image
    keypoints (and ``use_image``) the image signals are appended (a separate model key)."""
    sig = point_signals(motion, config)
    ranges = dict(BIN_RANGES)
    if use_image and has_image(motion):
        sig.update(image_signals(motion, config))
        ranges.update(IMAGE_BIN_RANGES)
    fps = motion.fps
    blocks = []
    for name, (lo, hi) in ranges.items():
        binned = _bins(sig[name], lo, hi, config.n_bins)
        for off in config.offsets_s:
            blocks.append(_shift(binned, round(off * fps)))
    w = max(1, round(2 * config.window_s * fps) | 1)
    h_min = minimum_filter1d(sig["h_low"], w, axis=0, mode="nearest")
    v_max = maximum_filter1d(sig["log_v_h"], w, axis=0, mode="nearest")
    blocks.append(_bins(h_min, *BIN_RANGES["h_low"], config.n_bins))
    blocks.append(_bins(v_max, *BIN_RANGES["log_v_h"], config.n_bins))
    blocks.append(np.ones((*sig["h_low"].shape, 1)))
    return np.concatenate(blocks, axis=-1)
