"""Array files: ``.npz`` and ``.json`` with ``joints`` (T, J, 3) and optional names and metadata; ``.npy``, the
bare joints array.

Keys read (all but ``joints`` optional): ``joint_names`` (J,), ``fps`` or ``time`` (T,),
``confidence`` or ``visibility`` (T, J), ``units`` ('m', 'mm', ...), ``up`` ('+z', '-y', ...),
``image_keypoints`` (T, J, 2), ``image_size`` (2,). This is the schema of ../shared/data and of
MediaPipe exports saved with numpy.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .base import RawPose, fps_from_time, reader

EXTRA_KEYS = ("image_keypoints", "image_size", "intrinsics")


def _scalar(value: Any) -> Any:
    arr = np.asarray(value)
    return arr.item() if arr.size == 1 else value  # 60, array(60.0) or array([60.0])


def _shape_hint(shape: tuple[int, ...]) -> str:
    """What a joints array of the wrong shape probably holds: several people, or coordinates flattened."""
    if len(shape) == 4 and shape[3] == 3:
        return (f": that looks like {shape[1]} people (frames, people, joints, 3); refine refines one person at a "
                "time, so save each as its own file (joints[:, k])")
    if len(shape) == 2 and shape[1] % 3 == 0:
        return f": if that is x, y, z per joint, reshape it to {shape[0], shape[1] // 3, 3}"
    return ""


def raw_from_mapping(data: dict[str, Any], path: Path, fmt: str) -> RawPose:
    """Build a RawPose from a dict of arrays, checking shapes and types."""
    if "joints" not in data:
        raise InputError(f"{path}: no 'joints' array (keys: {', '.join(sorted(data)) or 'none'})")
    try:
        joints = np.asarray(data["joints"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: 'joints' is not a numeric array ({exc})") from None
    if joints.ndim != 3 or joints.shape[2] != 3:
        raise InputError(f"{path}: 'joints' must have shape (frames, joints, 3), got {joints.shape}"
                         f"{_shape_hint(joints.shape)}")
    names = None
    if "joint_names" in data:
        names = [str(n) for n in np.asarray(data["joint_names"]).ravel()]
        if len(names) != joints.shape[1]:
            transposed = len(names) == joints.shape[0]
            raise InputError(f"{path}: {len(names)} joint_names for {joints.shape[1]} joints" + (
                f": the array looks like (joints, frames, 3); transpose it to {joints.shape[1], joints.shape[0], 3}"
                if transposed else ""))
    fps = None
    if "fps" in data:
        try:
            fps = float(_scalar(data["fps"]))
        except (TypeError, ValueError):
            raise InputError(f"{path}: 'fps' is not a number: {data['fps']!r}; pass --fps") from None
        if not (np.isfinite(fps) and fps > 0):
            raise InputError(f"{path}: fps is {fps}; it must be a positive finite number; pass --fps")
    meta: dict[str, Any] = {"format": fmt}
    if fps is None and "time" in data:
        fps = fps_from_time(data["time"], meta)
    conf = None
    for key in ("confidence", "visibility"):
        if key in data:
            conf = np.asarray(data[key], dtype=np.float64)
            if conf.shape != joints.shape[:2]:
                raise InputError(f"{path}: '{key}' must have shape {joints.shape[:2]}, got {conf.shape}")
            break
    units = str(_scalar(data["units"])) if "units" in data else None
    up = str(_scalar(data["up"])) if "up" in data else None
    extras = {k: np.asarray(data[k]) for k in EXTRA_KEYS if k in data}
    for key in ("source", "frame", "motion_type", "license"):
        if key in data:
            meta[key] = str(_scalar(data[key]))
    return RawPose(joints, names, fps, units, up, conf, extras, meta)


@reader(".npz")
def read_npz(path: Path) -> RawPose:
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise InputError(f"{path}: not a readable .npz file ({exc}); was it truncated?") from None
    return raw_from_mapping(data, path, "npz")


@reader(".npy")
def read_npy(path: Path) -> RawPose:
    """A bare (T, J, 3) array, as MotionBERT (``X3D.npy``) and VideoPose3D (``--viz-export``) save their 3-D joints:
    no names and no rate, so ``--skeleton`` and ``--fps`` say them."""
    try:
        joints = np.load(path, allow_pickle=False)
    except (OSError, EOFError, ValueError) as exc:
        raise InputError(f"{path}: not a readable .npy array ({exc}); was it truncated?") from None
    if joints.ndim == 4 and joints.shape[0] == 1:  # a batch of one clip
        joints = joints[0]
    raw = raw_from_mapping({"joints": joints}, path, "npy")
    raw.meta["fps_unknown"] = "a bare .npy array holds no frame rate (nor joint names: give --skeleton too)"
    return raw


@reader(".json")
def read_json(path: Path) -> RawPose:
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object with 'joints' and 'joint_names'")
    return raw_from_mapping(data, path, "json")
