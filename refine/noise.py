"""Monocular-like noise for clean motion (DESIGN 6): training inputs and benchmarks with known truth.

:func:`add_monocular_noise` turns a clean Motion (metres, +Z up) into what a monocular estimator
might return, in one of three frames, with every random choice drawn from ``default_rng(seed)`` in
a fixed order (so one seed gives the same noisy body in every frame). Applied in this order:

1. bone-length scale: ``x_j <- p + s (x_j - p)`` each frame, ``p`` the pelvis, ``s ~ U(scale_range)``
   (every bone length times ``s``; the pelvis path is unchanged);
2. white noise per joint and axis, ``N(0, white_sigma_m^2)``;
3. smooth noise per joint and axis: white noise low-passed at ``smooth_cutoff_hz`` and rescaled;
4. drift of the whole body along the camera ray: ``d(t) u(t)``, ``d`` a scalar signal low-passed at
   ``drift_cutoff_hz`` and rescaled, ``u(t)`` the unit ray from the camera centre to the clean pelvis,
   plus a steady creep ``v (t - t_mean) u(t)`` with ``|v| ~ U(ramp_speed_mps)`` (0 by default);
5. the output frame:

   - ``world``: +Z up kept; a floor tilt (rotation by ``U(tilt_range_deg)`` about a random
     horizontal axis through the mean pelvis) then a constant offset ``U(offset_range_m)`` along +Z;
   - ``cam``: camera coordinates (x right, y down, z forward) of a camera ``U(camera_distance_m)``
     from the mean pelvis at a random azimuth, looking at it with a pitch ``U(camera_pitch_deg)``
     (positive looks down);
   - ``rootrel``: ``cam`` with the pelvis subtracted in every frame (as MediaPipe world landmarks).

   For ``cam`` and ``rootrel`` the camera-frame joints (the noisy ones, or with ``image_from="clean"`` the
   clean ones, as an independent 2-D detector would see them) are also projected into a pinhole image with 2-D
   noise, as ``extras["image_keypoints"]`` (normalised) and ``extras["image_size"]``, as MediaPipe gives, with
   the camera's ``extras["intrinsics"]`` (fx, fy, cx, cy).

Low-passed signals: white noise on a span padded by one cutoff period at each end (so the clip sees
a stationary signal with no filter transients), a zero-lag Butterworth (``sosfiltfilt``, order
:data:`BUTTER_ORDER`), cropped to the clip, and rescaled to zero mean and standard deviation sigma
over the clip. A cutoff at or above the Nyquist frequency leaves the signal white.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation

from .errors import InputError
from .io.base import RawPose
from .motion import Motion

log = logging.getLogger(__name__)

FRAMES = ("world", "cam", "rootrel")
BUTTER_ORDER = 2
UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class NoiseConfig:
    """Magnitudes of the noise; lengths in metres, frequencies in Hz, angles in degrees.

    Ranges ``(lo, hi)`` are sampled uniformly once per call.
    """

    white_sigma_m: float = 0.015  # per joint and axis
    smooth_sigma_m: float = 0.020  # per joint and axis, std over the clip
    smooth_cutoff_hz: float = 2.0
    drift_sigma_m: float = 0.08  # along the camera ray, std over the clip
    drift_cutoff_hz: float = 0.3
    scale_range: tuple[float, float] = (0.93, 1.07)  # bone-length factor about the pelvis
    camera_distance_m: tuple[float, float] = (4.0, 6.0)  # camera centre to mean pelvis
    camera_pitch_deg: tuple[float, float] = (-5.0, 5.0)  # > 0 looks down
    offset_range_m: tuple[float, float] = (0.03, 0.08)  # world frame: floating offset along +Z
    tilt_range_deg: tuple[float, float] = (1.0, 3.0)  # world frame: floor tilt
    ramp_speed_mps: tuple[float, float] = (0.0, 0.0)  # steady drift along the camera ray (depth creep), m/s
    image_size: tuple[int, int] = (1280, 720)  # cam/rootrel: pinhole image of the noisy joints, pixels
    focal_px: float = 1280.0
    image_sigma_px: float = 3.0  # 2-D keypoint noise
    image_from: str = "noisy"  # keypoints of the noisy joints (a lifter's own 2-D) or of the clean ones (a detector)


def _band_limited(rng: np.random.Generator, n: int, channels: int, fps: float, cutoff_hz: float,
                  sigma: float) -> np.ndarray:
    """(n, channels) low-passed white noise with zero mean and std ``sigma`` per channel."""
    pad = int(np.ceil(fps / cutoff_hz))
    x = rng.standard_normal((n + 2 * pad, channels))
    if cutoff_hz < fps / 2:
        x = sosfiltfilt(butter(BUTTER_ORDER, cutoff_hz, fs=fps, output="sos"), x, axis=0)
    x = x[pad:pad + n]
    x = x - x.mean(axis=0)
    return sigma * x / np.maximum(x.std(axis=0), 1e-12)


def _camera(rng: np.random.Generator, target: np.ndarray, config: NoiseConfig) -> tuple[np.ndarray, dict]:
    """cam_from_world (4, 4) of a camera looking at ``target``, and its pose for the record.

    Forward f = (cos(pitch) cos(az), cos(pitch) sin(az), -sin(pitch)); x = f x Z / |f x Z| (right),
    y = f x x (down), z = f; centre c = target - distance f; cam_from_world = [R, -R c] with rows x, y, z.
    """
    azimuth = rng.uniform(0.0, 2 * np.pi)
    distance = rng.uniform(*config.camera_distance_m)
    pitch = np.radians(rng.uniform(*config.camera_pitch_deg))
    f = np.array([np.cos(pitch) * np.cos(azimuth), np.cos(pitch) * np.sin(azimuth), -np.sin(pitch)])
    x = np.cross(f, UP)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(f, x), f])
    centre = target - distance * f
    cam_from_world = np.eye(4)
    cam_from_world[:3, :3] = R
    cam_from_world[:3, 3] = -R @ centre
    pose = {"camera_centre_m": centre.tolist(), "camera_distance_m": float(distance),
            "camera_azimuth_deg": float(np.degrees(azimuth)), "camera_pitch_deg": float(np.degrees(pitch))}
    return cam_from_world, pose


def add_monocular_noise(motion: Motion, frame: str, seed: int, config: NoiseConfig = NoiseConfig()) -> Motion:
    """A noisy copy of a clean ``motion`` in ``frame`` ('world', 'cam' or 'rootrel'); see the module doc.

    The returned joints are the new input: ``world_from_input`` is the identity, ``unit_scale`` 1,
    ``root_relative`` True for 'rootrel'. ``source["noise"]`` records what was applied: frame, seed,
    config, scale, camera pose, ``cam_from_world``, ``output_from_world`` (the rigid map from the noisy
    world joints to the returned ones, before the pelvis subtraction of 'rootrel') and, for 'world',
    offset and tilt (drawn in every frame, so one seed gives one noisy body, but applied only there).
    ``confidence``, ``synthesized`` and ``extras`` are kept; ``source["clean"]`` is the clean source.
    """
    if frame not in FRAMES:
        raise InputError(f"frame must be one of {', '.join(FRAMES)}, got {frame!r}")
    if config.image_from not in ("noisy", "clean"):
        raise InputError(f"image_from must be 'noisy' or 'clean', got {config.image_from!r}")
    rng = np.random.default_rng(seed)
    T, J, _ = motion.joints.shape
    pelvis = motion["pelvis"]
    centre = pelvis.mean(axis=0)

    cam_from_world, camera = _camera(rng, centre, config)
    scale = rng.uniform(*config.scale_range)
    tilt_azimuth = rng.uniform(0.0, 2 * np.pi)
    tilt = np.radians(rng.uniform(*config.tilt_range_deg))
    offset = rng.uniform(*config.offset_range_m)

    joints = pelvis[:, None] + scale * (motion.joints - pelvis[:, None])
    joints = joints + rng.normal(0.0, config.white_sigma_m, (T, J, 3))
    joints = joints + _band_limited(rng, T, J * 3, motion.fps, config.smooth_cutoff_hz,
                                    config.smooth_sigma_m).reshape(T, J, 3)
    ray = pelvis - np.asarray(camera["camera_centre_m"])
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    drift = _band_limited(rng, T, 1, motion.fps, config.drift_cutoff_hz, config.drift_sigma_m)
    joints = joints + (drift * ray)[:, None]
    ramp = rng.uniform(*config.ramp_speed_mps) * rng.choice([-1.0, 1.0])  # drawn last: other draws unchanged
    joints = joints + (ramp * (motion.time - motion.time.mean()))[:, None, None] * ray[:, None]

    tilt_axis = np.array([np.cos(tilt_azimuth), np.sin(tilt_azimuth), 0.0])
    if frame == "world":
        R = Rotation.from_rotvec(tilt * tilt_axis).as_matrix()
        output_from_world = np.eye(4)
        output_from_world[:3, :3] = R
        output_from_world[:3, 3] = centre - R @ centre + offset * UP
    else:
        output_from_world = cam_from_world
    joints = joints @ output_from_world[:3, :3].T + output_from_world[:3, 3]
    extras = dict(motion.extras)
    if frame in ("cam", "rootrel"):
        clean = motion.joints @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
        extras.update(_image(joints if config.image_from == "noisy" else clean, rng, config))
    if frame == "rootrel":
        joints = joints - joints[:, [motion.index("pelvis")]]

    record = {"frame": frame, "seed": int(seed), "config": asdict(config), "scale": float(scale), **camera,
              "cam_from_world": cam_from_world.tolist(), "output_from_world": output_from_world.tolist()}
    if frame == "world":
        record |= {"offset_m": float(offset), "tilt_deg": float(np.degrees(tilt)), "tilt_axis": tilt_axis.tolist()}
    log.info("monocular noise (%s, seed %d): scale %.3f, camera %.1f m at %.0f deg", frame, seed, scale,
             camera["camera_distance_m"], camera["camera_azimuth_deg"])
    return motion.with_joints(joints, world_from_input=np.eye(4), unit_scale=1.0, root_relative=frame == "rootrel",
                              source={"noise": record, "clean": dict(motion.source)}, extras=extras)


def _image(cam_joints: np.ndarray, rng: np.random.Generator, config: NoiseConfig) -> dict[str, np.ndarray]:
    """Pinhole projection of camera-frame joints (x right, y down, z forward) with 2-D noise, as a
    2-D estimator's normalised keypoints: u = f x / z + W / 2, v = f y / z + H / 2, divided by (W, H); and the
    camera's intrinsics (f, f, W / 2, H / 2)."""
    W, H = config.image_size
    z = np.maximum(cam_joints[..., 2:3], 0.1)
    uv = config.focal_px * cam_joints[..., :2] / z + np.array([W / 2, H / 2])
    uv = uv + rng.normal(0.0, config.image_sigma_px, uv.shape)
    return {"image_keypoints": uv / np.array([W, H]), "image_size": np.array([W, H]),
            "intrinsics": np.array([config.focal_px, config.focal_px, W / 2, H / 2])}


def to_raw(noisy: Motion) -> RawPose:
    """The noisy motion as a user file would give it: joints, names, fps and confidence only.

    Units and up axis are left unknown (None) for the loader to infer; synthesized joints are NaN,
    as a file that lacks them.
    """
    joints = noisy.joints.copy()
    joints[:, noisy.synthesized] = np.nan
    extras = {k: v for k, v in noisy.extras.items() if k != "image_joints"}
    return RawPose(joints, list(noisy.joint_names), noisy.fps, confidence=noisy.confidence.copy(), extras=extras,
                   meta={"format": "noise", "noise": noisy.source.get("noise", {})})
