"""From a pose file to a Motion: names, gaps, units, up axis, synthesized joints.

The one path every reader's output takes (DESIGN 2)::

    RawPose --names--> canonical (T, 19, 3) with NaN for absent joints
            --gaps---> short NaN runs interpolated, long ones rejected
            --units--> metres (file, flag, or inferred from body height)
            --axes---> +Z up (file, flag, or inferred), recorded in world_from_input
            --synth--> absent joints from the default posture, flagged
            --path---> a global path whose feet never stop is dropped (root-relative from here on)
"""

from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..gaps import nan_runs, repair_gaps
from ..inference import (
    MAX_STILL_FOOT_SPEED,
    check_height,
    infer_units,
    infer_up,
    normalize_up,
    rotation_to_z_up,
    still_foot_speed,
    unit_scale,
)
from ..motion import MIN_FRAMES, Motion, estimate_height
from ..skeletons import CANONICAL_JOINTS, Source, get_preset, resolve_names
from ..synthesis import synthesize_missing
from .arrays import EXTRA_KEYS, raw_from_mapping
from .base import RawPose, read_raw

log = logging.getLogger(__name__)
PRESET_BY_COUNT = {33: ("mediapipe33",), 24: ("smpl24",), 25: ("body25",), 19: ("evalpack19",),
                   17: ("h36m17", "coco17")}  # the hint of a file without names
# Joint sets that open with a preset's joints: SMPL's 45 (24 + face, feet and finger tips), SMPL-H's 52 or 73 and
# SMPL-X's 55 or 127 (their first 22 are SMPL's body, all the preset reads), SPIN's 49 (VIBE: BODY_25 first)
LEADING_BODY = {"smpl24": (45, 52, 55, 73, 127), "body25": (49,)}
FIXED_ROOT_M = 1e-3  # a joint spanning less than this (m) over the clip is the origin of a root-relative pose
FIXED_ROOT_NEAR_M = 0.25  # ... when it stays this near the pelvis (m): a root joint, not a zero-filled gap
GLOBAL_PATH = ("keep", "drop")  # --global-path; None: dropped when the feet never stop (refine.inference)


def _sources(raw: RawPose, skeleton: str | None, path: Path) -> tuple[dict[str, Source], str]:
    K = raw.joints.shape[1]
    if skeleton is not None:
        preset = get_preset(skeleton)
        if raw.names is not None and set(n.lower() for n in raw.names) >= {
                n for g in preset.derive.values() for n in g}:
            return resolve_names(raw.names), preset.name
        N = len(preset.joint_names)
        if N != K and K not in LEADING_BODY.get(preset.name, ()):
            raise InputError(f"{path}: --skeleton {preset.name} has {N} joints, the file has {K}")
        if N < K:
            log.warning("%s: the file has %d joints; its first %d are read as --skeleton %s, the rest ignored",
                        path.name, K, N, preset.name)
        return preset.sources(), preset.name
    if raw.names is None:
        names = PRESET_BY_COUNT.get(K, ()) + tuple(p for p, counts in LEADING_BODY.items() if K in counts)
        guess = " or ".join(f"--skeleton {g}" for g in names)
        hint = f" ({K} joints: perhaps {guess})" if guess else ""
        raise InputError(f"{path}: the file has no joint names{hint}; pass --skeleton NAME "
                         f"or add a 'joint_names' array")
    return resolve_names(raw.names), "names"


def _to_canonical(raw: RawPose, sources: dict[str, Source]) -> tuple[np.ndarray, np.ndarray]:
    T = raw.joints.shape[0]
    joints = np.full((T, len(CANONICAL_JOINTS), 3), np.nan)
    conf = np.zeros((T, len(CANONICAL_JOINTS)))
    raw_conf = raw.confidence if raw.confidence is not None else np.ones(raw.joints.shape[:2])
    for j, name in enumerate(CANONICAL_JOINTS):
        if name in sources:
            idx = list(sources[name].indices)
            joints[:, j] = raw.joints[:, idx].mean(axis=1)
            conf[:, j] = raw_conf[:, idx].min(axis=1)
    return joints, np.clip(np.nan_to_num(conf), 0.0, 1.0)


def _normalised(kp: np.ndarray) -> bool:
    """Whether image keypoints are normalised to the image size: their median coordinate within 1.5 (points far
    outside the image, such as those of joints behind the camera, may lie anywhere)."""
    values = np.abs(kp[np.isfinite(kp)])
    return bool(values.size) and float(np.median(values)) <= 1.5


def _image_joints(raw: RawPose, sources: dict[str, Source]) -> np.ndarray | None:
    """Image keypoints (T, K, 2) of the file's joints mapped to canonical joints in pixels (T, 19, 2),
    NaN where absent; normalised keypoints are scaled by ``image_size`` (width, height)."""
    kp = raw.extras.get("image_keypoints")
    if kp is None or kp.ndim != 3 or kp.shape[:2] != raw.joints.shape[:2] or kp.shape[2] < 2:
        return None
    kp = np.asarray(kp[..., :2], dtype=np.float64)
    size = raw.extras.get("image_size")
    if size is not None and _normalised(kp):
        kp = kp * np.asarray(size, dtype=np.float64)[:2]
    out = np.full((kp.shape[0], len(CANONICAL_JOINTS), 2), np.nan)
    for j, name in enumerate(CANONICAL_JOINTS):
        if name in sources:
            out[:, j] = kp[:, list(sources[name].indices)].mean(axis=1)
    return out


def _intrinsics(raw: RawPose, flag: tuple[float, ...] | None, image: np.ndarray | None, skeleton: str,
                path: Path) -> tuple[np.ndarray | None, str]:
    """(fx, fy, cx, cy) in pixels and where they come from: ``flag``, else the file's ``intrinsics`` (a 3x3 matrix
    K, four numbers, or one focal length: principal point at the image centre, which needs ``image_size``), else,
    for MediaPipe world landmarks (camera axes by definition) with image keypoints and ``image_size``, an assumed
    camera: focal length the image diagonal (~53 degrees diagonal field of view, the prior of CLIFF, Li et al. 2022),
    principal point at the centre. ``flag`` () turns the image term off: (None, 'off')."""
    if flag == ():
        return None, "off (--intrinsics none)"
    given = flag if flag is not None else raw.extras.get("intrinsics")
    size = raw.extras.get("image_size")
    if given is None:
        if skeleton != "mediapipe33" or image is None or size is None:
            return None, "none"
        diagonal = float(np.hypot(size[0], size[1]))
        k = np.array([diagonal, diagonal, size[0] / 2, size[1] / 2], dtype=np.float64)
        return k, "assumed: MediaPipe, focal length the image diagonal (--intrinsics to give the camera's)"
    if image is None:
        log.warning("%s: intrinsics without image keypoints: the fit has no image term", path.name)
        return None, "none (intrinsics without image keypoints)"
    where = "--intrinsics" if flag is not None else f"{path}: intrinsics"
    k = np.asarray(given, dtype=np.float64)
    if k.shape == (3, 3):
        k = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]])
    elif k.size == 1:
        if size is None:
            raise InputError(f"{where}: one focal length puts the principal point at the image centre, but the file "
                             "has no image_size; give fx,fy,cx,cy")
        k = np.array([k.item(), k.item(), size[0] / 2, size[1] / 2], dtype=np.float64)
    elif k.shape != (4,):
        raise InputError(f"{where} must be a 3x3 matrix, fx,fy,cx,cy or one focal length in pixels; got shape "
                         f"{k.shape}")
    if not (np.isfinite(k).all() and k[0] > 0 and k[1] > 0):
        raise InputError(f"{where}: focal lengths must be positive and finite, got {k.tolist()}")
    if _normalised(image):
        raise InputError(f"{where}: the image keypoints look normalised (median within 1.5) and the file has no "
                         "image_size to turn them into pixels; add image_size (width, height)")
    return k, "flag" if flag is not None else "file"


def _collapsed_frames_missing(raw: RawPose, path: Path, provenance: dict) -> RawPose:
    """``raw`` with the frames whose joints all stand on one point made missing (NaN), their image keypoints too:
    an estimator's fill for a frame where it detected nobody (MediaPipe's landmarks saved as zeros). Gap repair
    then interpolates them where short and refuses them where long, as for any missing joint."""
    j = raw.joints
    finite = np.isfinite(j).all(axis=2)
    count = finite.sum(axis=1)
    x = np.where(finite[..., None], j, 0.0)
    centre = x.sum(axis=1, keepdims=True) / np.maximum(count, 1)[:, None, None]
    spread = np.max(np.abs(x - centre), axis=(1, 2), initial=0.0, where=finite[..., None])
    collapsed = (count >= 2) & (spread <= 1e-9 * (1.0 + np.max(np.abs(x), initial=0.0)))
    if not collapsed.any():
        return raw
    frames = np.flatnonzero(collapsed)
    runs = [f"{a}-{b - 1}" if b - a > 1 else f"{a}" for a, b in nan_runs(collapsed)]
    log.warning("%s: %d frame(s) have every joint on one point (%s): no detection there; taken as missing",
                path.name, len(frames), ", ".join(runs[:5]) + (", ..." if len(runs) > 5 else ""))
    provenance["collapsed_frames"] = frames.tolist()
    joints = j.copy()
    joints[collapsed] = np.nan
    extras = dict(raw.extras)
    image = extras.get("image_keypoints")
    if image is not None and len(image) == len(j):  # that frame's keypoints are the same fill
        extras["image_keypoints"] = np.where(collapsed[:, None, None], np.nan, np.asarray(image, dtype=np.float64))
    return dataclasses.replace(raw, joints=joints, extras=extras)


def motion_from_raw(raw: RawPose, path: Path | str = "<memory>", *, skeleton: str | None = None,
                    fps: float | None = None, up: str | None = None, units: str | float | None = None,
                    max_gap_s: float = 0.25, global_path: str | None = None,
                    intrinsics: tuple[float, ...] | None = None) -> Motion:
    """Make a Motion from what a reader returned; flags override what the file says."""
    path = Path(path)
    j = raw.joints
    if j.ndim != 3 or j.shape[2] != 3:
        raise InputError(f"{path}: joints must have shape (frames, joints, 3), got {j.shape}")
    if j.shape[0] < MIN_FRAMES:
        raise InputError(f"{path}: only {j.shape[0]} frames; refine needs at least {MIN_FRAMES}")
    if not np.isfinite(j).any():
        raise InputError(f"{path}: every joint value is NaN or infinite; nothing to refine")
    provenance: dict = {"path": str(path), **raw.meta}

    if fps is not None:
        if not (np.isfinite(fps) and fps > 0):
            raise InputError(f"--fps must be a positive finite number, got {fps}")
        if raw.fps is not None and abs(raw.fps - fps) > 1e-6 * fps:
            log.warning("--fps %g overrides the file's %g", fps, raw.fps)
        provenance["fps_from"] = "flag"
    elif raw.fps is not None:
        fps = raw.fps
        provenance["fps_from"] = "file"
    else:
        said = raw.meta.get("fps_unknown", "the file does not say its frame rate")
        raise InputError(f"{path}: {said}; pass --fps")

    raw = _collapsed_frames_missing(raw, path, provenance)
    sources, skeleton_used = _sources(raw, skeleton, path)
    provenance["skeleton"] = skeleton_used
    image = _image_joints(raw, sources)
    camera_k, provenance["intrinsics_from"] = _intrinsics(raw, intrinsics, image, skeleton_used, path)
    joints, conf = _to_canonical(raw, sources)
    present = np.isfinite(joints).all(axis=2).any(axis=0)
    joints, repaired, gaps = repair_gaps(joints, list(CANONICAL_JOINTS), fps, max_gap_s)
    conf[repaired] = 0.0
    if gaps:
        log.warning("interpolated %d short gap(s): %s", len(gaps),
                    ", ".join(f"{g['joint']} {g['start']}-{g['end'] - 1}" for g in gaps[:5]))
    provenance["gaps_interpolated"] = gaps
    if image is not None:  # the image keypoints of those frames too: a missing frame would switch off every
        try:  # image cue of the clip (the contact features need all of it)
            image = repair_gaps(image, list(CANONICAL_JOINTS), fps, max_gap_s)[0]
        except InputError:
            log.warning("image keypoints missing for longer than %.2f s: left out where missing", max_gap_s)

    height_file = estimate_height(joints, CANONICAL_JOINTS)
    if units is None and raw.units is not None:
        units, provenance["units_from"] = raw.units, "file"
    elif units is not None:
        provenance["units_from"] = "flag"
    else:
        units, provenance["units_from"] = infer_units(height_file), "inferred"
    scale = unit_scale(units)
    check_height(height_file, scale, str(units))
    provenance["units"] = str(units)

    if up is None and raw.up is not None:
        up, provenance["up_from"] = raw.up, "file"
    elif up is not None:
        provenance["up_from"] = "flag"
    else:
        up, provenance["up_from"] = infer_up(joints, present), "inferred"
    up = normalize_up(str(up))
    R = rotation_to_z_up(up)
    provenance["up"] = up
    joints = scale * joints @ R.T

    joints, synthesized = synthesize_missing(joints, present)
    conf[:, synthesized] = 0.0
    provenance["synthesized"] = [n for n, s in zip(CANONICAL_JOINTS, synthesized, strict=True) if s]
    pelvis = joints[:, CANONICAL_JOINTS.index("pelvis")]
    root_relative = bool(np.all(np.ptp(pelvis, axis=0) < FIXED_ROOT_M))
    root = None
    if not root_relative:  # names: a nameless file's are its preset's
        with np.errstate(invalid="ignore"):  # an infinite value (a gap) stays non-finite and rules its joint out
            root = _fixed_root(scale * raw.joints @ R.T, pelvis, raw.names or get_preset(skeleton_used).joint_names)
    if root is not None:
        log.info("input joint %r never moves: root-relative input; its pelvis is put at the origin", root)
        joints, root_relative = joints - pelvis[:, None], True
        provenance["root_joint"] = root
    if not root_relative and _drop_path(joints, float(fps), global_path, provenance):
        joints, root_relative = joints - pelvis[:, None], True
    world_from_input = np.eye(4)
    world_from_input[:3, :3] = R
    extras = dict(raw.extras)
    if image is not None:
        extras["image_joints"] = image
    extras.pop("intrinsics", None)
    if camera_k is not None:
        extras["intrinsics"] = camera_k
        provenance["intrinsics"] = camera_k.tolist()
    motion = Motion(joints, CANONICAL_JOINTS, float(fps), conf, synthesized, world_from_input, scale,
                    root_relative, provenance, extras)
    log.info("loaded %s: %d frames at %g fps (%.1f s), height %.2f m, units %s, up %s%s", path.name,
             motion.n_frames, motion.fps, motion.duration, motion.body_height(), units, up,
             ", root-relative" if root_relative else "")
    return motion


def _fixed_root(raw_joints: np.ndarray, pelvis: np.ndarray, names: Sequence[str]) -> str | None:
    """The input joint an estimator made the origin of a root-relative pose, or None.

    Root-relative estimates (VideoPose3D and MotionBERT's H3.6M 'hip', SMPL's own pelvis) hold one joint of
    their own at a constant point, which need not be the canonical mid-hips pelvis: a joint whose every
    coordinate spans less than ``FIXED_ROOT_M`` while staying within ``FIXED_ROOT_NEAR_M`` of the pelvis (a
    joint a file fills with zeros where missing does not follow the body). Metres, +Z up.
    """
    for j in np.flatnonzero(np.isfinite(raw_joints).all(axis=(0, 2))):
        x = raw_joints[:, j]
        if np.ptp(x, axis=0).max() < FIXED_ROOT_M and np.linalg.norm(x - pelvis, axis=1).max() < FIXED_ROOT_NEAR_M:
            return str(names[j]) if j < len(names) else f"joint {j}"  # past a leading preset's names: unnamed
    return None


def _drop_path(joints: np.ndarray, fps: float, global_path: str | None, provenance: dict) -> bool:
    """Whether to drop the global path: on request, or (``global_path`` None) when the slowest foot moves
    faster than ``MAX_STILL_FOOT_SPEED`` body heights per second; recorded in ``provenance['global_path']``."""
    if global_path is not None and global_path not in GLOBAL_PATH:
        raise InputError(f"--global-path must be one of {', '.join(GLOBAL_PATH)}, got {global_path!r}")
    speed = still_foot_speed(joints, fps) / estimate_height(joints, CANONICAL_JOINTS)
    drop = global_path == "drop" or (global_path is None and speed > MAX_STILL_FOOT_SPEED)
    provenance["global_path"] = {"kept": not drop, "from": "flag" if global_path else "inferred",
                                 "still_foot_speed_heights_per_s": round(speed, 4)}
    if drop and global_path is None:
        log.warning("the input's global path is implausible: its feet never stop (slowest foot %.2f body heights/s, "
                    "limit %.2f: an estimator's depth drift?). It is dropped and "
                    "recovered from the foot contacts, as for root-relative input; pass --global-path keep to keep it",
                    speed, MAX_STILL_FOOT_SPEED)
    return drop


def load(path: str | Path, skeleton: str | None = None, fps: float | None = None, up: str | None = None,
         units: str | float | None = None, max_gap_s: float = 0.25, global_path: str | None = None,
         intrinsics: tuple[float, ...] | None = None) -> Motion:
    """Read a pose file (any registered format) into a Motion in metres, +Z up, canonical names.

    Parameters override what the file says; what neither says is inferred (see refine.inference)
    or is an InputError naming the flag to pass. ``global_path``: 'keep', 'drop', or None to drop it
    only when its feet never stop (the Motion is then root-relative: the later stages recover a path).
    ``intrinsics``: the camera of the file's image keypoints, (fx, fy, cx, cy) or one focal length in pixels
    (for MediaPipe files without them, one is assumed; () for none); with them the joints are taken to be that
    camera's coordinates, and the kinematic fit also matches the keypoints (:mod:`refine.kinematics.camera`).
    """
    return motion_from_raw(read_raw(path), path, skeleton=skeleton, fps=fps, up=up, units=units,
                           max_gap_s=max_gap_s, global_path=global_path, intrinsics=intrinsics)


def from_arrays(joints: np.ndarray, fps: float | None = None, joint_names: Sequence[str] | None = None,
                skeleton: str | None = None, confidence: np.ndarray | None = None, up: str | None = None,
                units: str | float | None = None, max_gap_s: float = 0.25, global_path: str | None = None,
                intrinsics: tuple[float, ...] | None = None, **extras: np.ndarray) -> Motion:
    """A Motion from arrays in memory (an estimator's output in a script), read as :func:`load` reads a file:
    ``joints`` (T, J, 3) in any units and axes, named by ``joint_names`` or ordered as ``skeleton``; what is not
    given is inferred (units, up) or an InputError naming the argument (``fps``). ``extras``: per-frame arrays a
    file may carry, e.g. ``image_keypoints`` (T, J, 2) with ``image_size``."""
    unknown = sorted(set(extras) - set(EXTRA_KEYS))
    if unknown:
        raise InputError(f"from_arrays: unknown array(s) {', '.join(unknown)}; it takes {', '.join(EXTRA_KEYS)}")
    given = {"joints": joints, "joint_names": joint_names, "confidence": confidence, **extras}
    try:  # the checks of a file's arrays (shapes, with what a wrong one probably holds), then the loader's
        raw = raw_from_mapping({k: v for k, v in given.items() if v is not None}, Path("<arrays>"), "arrays")
        return motion_from_raw(raw, "<arrays>", skeleton=skeleton, fps=fps, up=up, units=units, max_gap_s=max_gap_s,
                               global_path=global_path, intrinsics=intrinsics)
    except InputError as exc:  # the loader names command-line flags and a file: here they are arguments
        value = r"(?: ([A-Z]+|\w*\d[\w.]*|[+-][xyz]|m|cm|mm|inch|keep|drop)\b)?"  # a value: NAME, mediapipe33, mm, +y
        message = re.sub(r"--([a-z-]+)" + value, lambda m: f"{m.group(1).replace('-', '_')}={m.group(2) or ''}",
                         str(exc))
        message = message.replace("or add a 'joint_names' array", "or joint_names=")
        raise InputError(message.replace("<arrays>: ", "").replace("the file", "the input")) from None
