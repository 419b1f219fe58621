"""Where the floor is in a static camera's image, and the prior that a foot far above it is not on it.

A static camera sees the floor at depth d on image row y_g = a + f H / d below the horizon row a (camera
height H, focal length f, pitch small); the body's image leg length is s = f L / d. Both scale as 1 / d, so
over a clip the floor row is a line in s:

    y_g(t) = a + b s(t),    b = H / L,

whatever the path does in depth. a and b come from the clip itself: the 90 % quantile regression of the lowest
foot point's row on s (a foot is on the floor much of the time, and never below it). Where s varies by less
than ``MIN_SCALE_SPREAD`` (the body keeps its depth) a and b cannot be told apart, and the floor row is the
plain 90 % quantile. A point's height above the floor, in its frame's leg lengths, is h = (y_g - y) / s
(s from the least foreshortened bones: :func:`image_leg_lengths`).

The learned model sees feet only over the heights of its training clips (up to ~0.5 leg lengths in swing);
a foot hanging from a bar, 1-2 leg lengths up, is out of its range and looked like standing (mediapipe33:
mu02, pu02). :class:`GroundLinePrior` is a fixed rule, not learned: it lowers the contact score by
``slope`` per leg length above ``max_height``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter

from ..motion import Motion
from ..signal import lowpass
from ..skeletons import CONTACT_POINTS
from .features import FeatureConfig, has_image, leg_length

QUANTILE = 0.9
MIN_SCALE_SPREAD = 0.2  # 5-95 % spread of s / its median below which the floor row is one constant
SCALE_WINDOW_S = 1.0  # the leg length's running median (foreshortening and keypoint noise)


SCALE_BONES = (("l_hip", "l_knee"), ("r_hip", "r_knee"), ("l_knee", "l_ankle"), ("r_knee", "r_ankle"),
               ("l_shoulder", "l_elbow"), ("r_shoulder", "r_elbow"), ("l_elbow", "l_wrist"), ("r_elbow", "r_wrist"),
               ("pelvis", "neck"), ("l_shoulder", "r_shoulder"), ("l_hip", "r_hip"))
SCALE_PERCENTILE = 80  # over the bones: the least foreshortened ones show the image scale


def image_leg_lengths(motion: Motion) -> np.ndarray:
    """(T,) the leg length (thigh + shank) in pixels at each frame's depth: the image scale f / d times the 3-D
    leg length. Bent or turned limbs look short (a squat's thighs, seen from the front, nearly vanish), so the
    scale is the ``SCALE_PERCENTILE`` percentile over :data:`SCALE_BONES` of image length / 3-D length (a bone
    parallel to the image shows f / d), then a running median over ``SCALE_WINDOW_S``."""
    img, joints, names = motion.extras["image_joints"], motion.joints, motion.joint_names
    ratios = []
    for a, b in SCALE_BONES:
        i, j = names.index(a), names.index(b)
        length = float(np.nanmedian(np.linalg.norm(joints[:, i] - joints[:, j], axis=1)))
        ratios.append(np.linalg.norm(img[:, i] - img[:, j], axis=1) / max(length, 1e-6))
    scale = np.nanpercentile(np.stack(ratios, axis=1), SCALE_PERCENTILE, axis=1)
    scale = median_filter(scale, size=max(1, round(SCALE_WINDOW_S * motion.fps) | 1), mode="nearest")
    return scale * leg_length(motion)


def quantile_line(x: np.ndarray, y: np.ndarray, q: float = QUANTILE, iters: int = 50) -> tuple[float, float]:
    """(a, b) minimising sum rho_q((y - a - b x) / x), rho_q(r) = r (q - [r < 0]), by iteratively reweighted
    least squares: the line that q of the points lie below, its misfit measured in units of x (leg lengths, so
    that frames close to the camera, large in the image, do not outweigh the rest)."""
    A = np.column_stack([np.ones_like(x), x]) / x[:, None]
    z = y / x
    coef = np.linalg.lstsq(A, z, rcond=None)[0]
    for _ in range(iters):
        r = z - A @ coef
        w = np.where(r >= 0, q, 1 - q) / np.maximum(np.abs(r), 1e-6)
        coef = np.linalg.lstsq(A * np.sqrt(w)[:, None], z * np.sqrt(w), rcond=None)[0]
    return float(coef[0]), float(coef[1])


def ground_line_heights(motion: Motion) -> np.ndarray:
    """(T, 4) height of each foot point (``CONTACT_POINTS``) above the clip's image floor row, in that frame's
    image leg lengths (rows grow downwards)."""
    names = motion.joint_names
    s = image_leg_lengths(motion)
    uv = motion.extras["image_joints"][:, [names.index(n) for n in CONTACT_POINTS]]
    v = lowpass(uv, motion.fps, FeatureConfig.cutoff_hz)[..., 1]  # smoothed as the contact features are
    lowest = v.max(axis=1)
    spread = (np.percentile(s, 95) - np.percentile(s, 5)) / max(float(np.median(s)), 1e-9)
    if spread >= MIN_SCALE_SPREAD:
        a, b = quantile_line(s, lowest)
        floor_row = a + b * s
    else:
        floor_row = np.full(len(s), np.percentile(lowest, 100 * QUANTILE))
    return (floor_row[:, None] - v) / np.maximum(s, 1e-9)[:, None]


@dataclass(frozen=True)
class GroundLinePrior:
    """A foot point more than ``max_height`` image leg lengths above the floor row is not on the floor: its
    contact score falls by ``slope`` per leg length beyond. Only for motions with image keypoints of a static
    camera (:func:`~.features.has_image`); ``max_height`` None: off.

    On mediapipe33 (held out: no parkour clip is trained on) mean foot-level F1 0.670 -> 0.722 (mu02 0.535 ->
    0.842, pu02 0.670 -> 0.726; 0.4-0.7 give about the same, 1.0 0.711). On 80 noisy camera-frame copies of the
    training clips with their synthetic pinhole keypoints 0.9346 -> 0.9335 (at 0.5: 0.9327): the worst, a 36 m
    treadmill-belt run filmed from 5 m with a 1 m/s depth creep, 0.94 -> 0.90."""

    max_height: float | None = 0.7
    slope: float = 20.0

    def offsets(self, motion: Motion) -> np.ndarray:
        """(T, 4) to add to the learned contact scores: <= 0."""
        out = np.zeros((motion.n_frames, len(CONTACT_POINTS)))
        if self.max_height is None or not has_image(motion):
            return out
        return out - self.slope * np.maximum(ground_line_heights(motion) - self.max_height, 0.0)
