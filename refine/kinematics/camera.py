"""The camera of the 2-D reprojection term: a pinhole at a fixed pose, and the image keypoints it saw.

A world point x (metres, +Z up) is at p = R x + t in camera coordinates (x right, y down, z forward) and is
imaged at

    pi(x) = (fx p_x / p_z + cx,  fy p_y / p_z + cy)  pixels,
    d pi / d x = [[fx / p_z, 0, -fx p_x / p_z^2], [0, fy / p_z, -fy p_y / p_z^2]] R.

Image keypoints together with intrinsics mean that the input joints are in that camera's coordinates, as
monocular estimators write them (VIBE/WHAM camera-frame output, MediaPipe world landmarks). The loader's
rotation to +Z up, ``world_from_input``, is then the camera's orientation: R = R_in'. A camera-frame input with
its global path also fixes t = 0 (the camera at the input's origin; the projection is blind to the loader's
unit scale). A root-relative one has lost t with its path, and t is fitted to the current pose (:meth:`fitted_to`).
Points nearer than ``MIN_DEPTH_M`` (or behind the camera) are not imaged: their residual is zero.

A camera-frame input without keypoints (y down, the body in front of the origin: :func:`bearings_of`) still says
where its camera is, and a monocular estimate is firm across the camera's rays and loose along them (its depth
drifts). Its own joints, projected by a nominal camera (focal length ``BEARING_FOCAL_PX``, principal point 0),
are then its keypoints: the term holds each joint's bearing from the camera, not its depth. Across the ray its
scale is hypot(sigma_px z / f, sigma_model) (3.2 cm at 5 m with the defaults, about the shape term's 3 cm).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..motion import Motion

MIN_DEPTH_M = 0.1
IMAGE_MARGIN = 0.1  # keypoints this far (a fraction of the image size) outside the image are not used
BEARING_FOCAL_PX = 1000.0  # the nominal camera of a camera-frame input's bearings
MIN_CAMERA_DISTANCE_M = 1.0  # a camera-frame input has its body at least this far in front of the origin
MAX_OFF_AXIS = 1.5  # and within this |x| / z, |y| / z of the optical axis (a 112 degree field of view)


@dataclass(frozen=True, eq=False)
class Camera:
    """Pinhole camera: world-to-camera rotation (3, 3) and translation (3,), intrinsics (fx, fy, cx, cy) pixels;
    ``fixed``: whether t is known (camera-frame input) or fitted (root-relative input)."""

    rotation: np.ndarray
    translation: np.ndarray
    intrinsics: np.ndarray
    fixed: bool = True

    def coordinates(self, x: np.ndarray) -> np.ndarray:
        """Camera coordinates p = R x + t of world points x (..., 3)."""
        return x @ self.rotation.T + self.translation

    def project(self, x: np.ndarray, depth: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Pixels pi(x) (..., 2) and whether each point is imaged (depth >= MIN_DEPTH_M) (...). With ``depth``
        (...), each point is divided by that depth instead of its own (see :class:`Keypoints`)."""
        p = self.coordinates(x)
        z = p[..., 2] if depth is None else depth
        seen = z >= MIN_DEPTH_M
        z = np.where(seen, z, 1.0)[..., None]
        fx, fy, cx, cy = self.intrinsics
        return p[..., :2] / z * np.array([fx, fy]) + np.array([cx, cy]), seen

    def jacobian(self, x: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        """d pi / d x (..., 2, 3) (of :meth:`project` with the same ``depth``); zero for points not imaged."""
        p = self.coordinates(x)
        z = p[..., 2] if depth is None else depth
        seen = z >= MIN_DEPTH_M
        z = np.where(seen, z, 1.0)
        fx, fy = self.intrinsics[:2]
        d = np.zeros(p.shape[:-1] + (2, 3))
        d[..., 0, 0], d[..., 1, 1] = fx / z, fy / z
        if depth is None:
            d[..., 0, 2], d[..., 1, 2] = -fx * p[..., 0] / z**2, -fy * p[..., 1] / z**2
        return (d * seen[..., None, None]) @ self.rotation

    def fitted_to(self, x: np.ndarray, uv: np.ndarray, weight: np.ndarray, rounds: int = 3) -> Camera:
        """This camera with the static translation t that best reprojects the points x (T, J, 3) onto uv
        (T, J, 2) (weights (T, J)): least squares in t of fx (q_x + t_x) - u'_x (q_z + t_z) = 0 and its y row,
        q = R x, u' = u - c, each row divided by the depth of the previous round (1 in the first), which
        makes it the pixel error."""
        if self.fixed:
            return self
        fx, fy, cx, cy = self.intrinsics
        q = (x @ self.rotation.T).reshape(-1, 3)
        du = (uv - np.array([cx, cy])).reshape(-1, 2)
        w = weight.ravel()
        ok = w > 0
        q, du, w = q[ok], du[ok], w[ok]
        if len(q) < 3:
            return self
        zero = np.zeros(len(q))
        rows = np.concatenate([np.stack([np.full(len(q), fx), zero, -du[:, 0]], axis=1),
                               np.stack([zero, np.full(len(q), fy), -du[:, 1]], axis=1)])
        rhs = np.concatenate([du[:, 0] * q[:, 2] - fx * q[:, 0], du[:, 1] * q[:, 2] - fy * q[:, 1]])
        depth = np.ones(len(q))
        t = self.translation
        for _ in range(rounds):
            s = np.tile(w / depth, 2)
            t = np.linalg.lstsq(rows * s[:, None], rhs * s, rcond=None)[0]
            depth = np.maximum(q[:, 2] + t[2], MIN_DEPTH_M)
        return replace(self, translation=t)

    def error_px(self, x: np.ndarray, uv: np.ndarray, weight: np.ndarray,
                 statistic: Callable[[np.ndarray], float] = np.mean) -> float:
        """Mean (or ``statistic``) pixel distance of imaged, weighted points (NaN when there are none)."""
        pix, seen = self.project(x)
        ok = seen & (weight > 0)
        return float(statistic(np.linalg.norm(pix - uv, axis=-1)[ok])) if ok.any() else float("nan")


@dataclass(frozen=True, eq=False)
class Keypoints:
    """Image keypoints of the canonical joints seen by ``camera``: pixels uv (T, J, 2) (0 where absent) and a
    weight per point (T, J) (0 where absent)."""

    camera: Camera
    uv: np.ndarray
    weight: np.ndarray
    depth: np.ndarray | None = None  # (T, J): held depths of the projection, or None (each point's own)

    @staticmethod
    def where(ok: np.ndarray, camera: Camera, uv: np.ndarray, weight: np.ndarray) -> Keypoints:
        """Keypoints uv (T, J, 2) with weights (T, J) where ``ok`` (T, J), absent (0) elsewhere."""
        return Keypoints(camera, np.where(ok[..., None], uv, 0.0), np.where(ok, weight, 0.0))

    def window(self, a: int, b: int) -> Keypoints:
        depth = None if self.depth is None else self.depth[a:b]
        return replace(self, uv=self.uv[a:b], weight=self.weight[a:b], depth=depth)


def _input_rotation(motion: Motion) -> np.ndarray:
    """R = R_in': the world-to-camera rotation of a camera-frame input (module docstring)."""
    return np.asarray(motion.world_from_input, dtype=float)[:3, :3].T


def camera_of(motion: Motion) -> Camera | None:
    """The camera that the motion's image keypoints and intrinsics imply (module docstring), or None when it
    has not both."""
    k = motion.extras.get("intrinsics")
    if k is None or motion.extras.get("image_joints") is None:
        return None
    return Camera(_input_rotation(motion), np.zeros(3), np.asarray(k, dtype=float), fixed=not motion.root_relative)


def keypoints_of(motion: Motion, confidence: np.ndarray) -> Keypoints | None:
    """The motion's image keypoints with weights ``confidence`` (T, J) where they are finite and, when the image
    size is known, within ``IMAGE_MARGIN`` of the image (a detector sees nothing beyond it); or None."""
    camera = camera_of(motion)
    if camera is None:
        return None
    uv = np.asarray(motion.extras["image_joints"], dtype=float)
    ok = np.isfinite(uv).all(axis=-1)
    size = motion.extras.get("image_size")
    if size is not None:
        size = np.asarray(size, dtype=float)[:2]
        with np.errstate(invalid="ignore"):
            ok &= np.all((uv >= -IMAGE_MARGIN * size) & (uv <= (1 + IMAGE_MARGIN) * size), axis=-1)
    return Keypoints.where(ok, camera, uv, confidence)


def bearings_of(motion: Motion, confidence: np.ndarray) -> Keypoints | None:
    """A camera-frame input's own joints as keypoints of a nominal camera at its origin (module docstring), or
    None unless the input is in camera axes (y down, as the loader found or was told) with its global path and
    its body (median pelvis) at least ``MIN_CAMERA_DISTANCE_M`` in front of the origin within ``MAX_OFF_AXIS``."""
    if motion.root_relative or motion.source.get("up") != "-y":
        return None
    camera = Camera(_input_rotation(motion), np.zeros(3), np.array([BEARING_FOCAL_PX, BEARING_FOCAL_PX, 0.0, 0.0]))
    pelvis = np.nanmedian(camera.coordinates(motion["pelvis"]), axis=0)
    if not (pelvis[2] >= MIN_CAMERA_DISTANCE_M and np.all(np.abs(pelvis[:2]) <= MAX_OFF_AXIS * pelvis[2])):
        return None
    uv, seen = camera.project(motion.joints)
    return Keypoints.where(seen & np.isfinite(uv).all(axis=-1), camera, uv, confidence)
