"""BVH (Biovision hierarchy) motion files: a reader to canonical joints and a writer for animators.

Reading
-------
The HIERARCHY (ROOT / JOINT / End Site, any CHANNELS per joint) and the MOTION block are parsed and
forward-kinematised for all frames at once. A joint's local transform is its translation followed
by its rotation: position channels replace the OFFSET on their axes (whatever their place in the
channel list), and the rotation channels compose intrinsically in the order written,
``Zrotation Xrotation Yrotation`` -> R = Rz @ Rx @ Ry (degrees). World: p_j = p_parent + R_parent t_j,
R_j = R_parent R_local.

Canonical joints from BVH joint names (namespace such as ``mixamorig:`` dropped, split into words
at case changes, digits and ``_ . - :``, a ``left``/``l`` or ``right``/``r`` word gives the side):

- hips, knees, ankles, toe bases, shoulders (the upper-arm joint), elbows and wrists are skeleton
  joints, chosen by word in order of preference (see ``_ROLES``: e.g. ``upperarm`` > ``arm`` >
  ``shoulder``, since Mixamo/cgspeed ``LeftShoulder`` is the clavicle above ``LeftArm``; ``ankle`` >
  ``foot`` and ``foot`` is the toe base only below an ``ankle``, as in SMPL). Each joint down a limb
  must descend from the one above it (hip > knee > ankle > toe, shoulder > elbow > wrist).
- neck = the neck-base joint: the first ``neck`` joint below the torso with a non-zero offset from
  it (CMU ``lowerneck`` and cgspeed ``Neck`` sit on the chest joint with a zero offset).
- head = midpoint of the ``Head`` joint and its End Site (or a leaf child named ``...end``/``...top``,
  e.g. Mixamo ``HeadTop_End``); the Head joint itself when it has neither.
- pelvis = midpoint of the two hip joints (the ``Hips`` root of most rigs sits elsewhere).
- heel = a ``heel`` joint if the rig has one; otherwise a point fixed in the foot (ankle) frame,
  directly below the ankle at the toe joint's height in the frame where that ankle is lowest.
  "Below" is along the file's up axis, taken as the coordinate axis closest to the median
  head-minus-ankles direction (the heel is the one rule that needs it; the loader infers up itself).

Writing
-------
See :func:`write_bvh`.
"""

from __future__ import annotations

import logging
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import InputError
from ..motion import Motion
from ..skeletons import CANONICAL_JOINTS
from .base import RawPose, reader

log = logging.getLogger(__name__)

# Limb role of a BVH joint from its name's words (side removed, joined): (role, preference rank).
_ROLES: dict[str, list[tuple[str, int]]] = {
    "hip": [("hip", 0)], "upperleg": [("hip", 1)], "upleg": [("hip", 1)], "thigh": [("hip", 2)],
    "knee": [("knee", 0)], "lowerleg": [("knee", 1)], "shin": [("knee", 1)], "leg": [("knee", 2)],
    "calf": [("knee", 2)],
    "ankle": [("ankle", 0)], "foot": [("ankle", 1), ("toe", 3)],
    "toebase": [("toe", 0)], "toe": [("toe", 1)], "toes": [("toe", 1)], "ball": [("toe", 2)],
    "heel": [("heel", 0)],
    "upperarm": [("shoulder", 0)], "arm": [("shoulder", 1)], "shoulder": [("shoulder", 2)],
    "elbow": [("elbow", 0)], "forearm": [("elbow", 1)], "lowerarm": [("elbow", 1)],
    "wrist": [("wrist", 0)], "hand": [("wrist", 1)],
}
_CHAINS = (("hip", "knee", "ankle", "toe"), ("shoulder", "elbow", "wrist"))
_SIDES = {"left": "l", "l": "l", "right": "r", "r": "r"}
_CHANNELS = {f"{a}{kind}": (kind, i) for i, a in enumerate("xyz") for kind in ("position", "rotation")}


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    channels: list[tuple[str, int]] = field(default_factory=list)
    end_site: np.ndarray | None = None
    children: list[int] = field(default_factory=list)


@dataclass
class _Bvh:
    joints: list[_Joint]
    frame_time: float
    values: np.ndarray  # (T, total channels)


# ---------------------------------------------------------------------------------------------------
# parsing


class _Tokens:
    """Whitespace-separated words of the HIERARCHY section with their line numbers."""

    def __init__(self, lines: list[str]) -> None:
        self.words = [(w, i + 1) for i, text in enumerate(lines) for w in text.split()]
        self.end_line = len(lines)
        self.pos = 0

    def next(self, what: str) -> tuple[str, int]:
        if self.pos == len(self.words):
            raise InputError(f"line {self.end_line}: the hierarchy ends where {what} was expected")
        self.pos += 1
        return self.words[self.pos - 1]

    def expect(self, keyword: str) -> int:
        word, line = self.next(keyword)
        if word.upper() != keyword.upper():
            raise InputError(f"line {line}: expected {keyword!r}, got {word!r}")
        return line

    def numbers(self, n: int, what: str) -> np.ndarray:
        words = [self.next(what) for _ in range(n)]
        try:
            return np.array([float(w) for w, _ in words])
        except ValueError:
            raise InputError(f"line {words[0][1]}: {what} must be {n} numbers, "
                             f"got {' '.join(w for w, _ in words)!r}") from None


def _parse_joint(tokens: _Tokens, joints: list[_Joint], parent: int) -> None:
    """``NAME { OFFSET x y z CHANNELS n ... (JOINT ... | End Site { OFFSET x y z })* }``."""
    name, _ = tokens.next("a joint name")
    joint = _Joint(name, parent)
    index = len(joints)
    joints.append(joint)
    if parent >= 0:
        joints[parent].children.append(index)
    tokens.expect("{")
    tokens.expect("OFFSET")
    joint.offset = tokens.numbers(3, "OFFSET")
    while True:
        word, line = tokens.next("'}'")
        key = word.upper()
        if key == "CHANNELS" and not joint.channels:
            joint.channels = _parse_channels(tokens, line)
        elif key == "JOINT":
            _parse_joint(tokens, joints, index)
        elif key == "END":
            tokens.expect("Site")
            tokens.expect("{")
            tokens.expect("OFFSET")
            end = tokens.numbers(3, "End Site OFFSET")
            joint.end_site = end if joint.end_site is None else joint.end_site
            tokens.expect("}")
        elif key == "}":
            return
        else:
            raise InputError(f"line {line}: unexpected {word!r} in joint {name}")


def _parse_channels(tokens: _Tokens, line: int) -> list[tuple[str, int]]:
    count, _ = tokens.next("the channel count")
    if not count.isdigit():
        raise InputError(f"line {line}: CHANNELS must be followed by a count, got {count!r}")
    channels: list[tuple[str, int]] = []
    for _ in range(int(count)):
        name, line = tokens.next("a channel name")
        ch = _CHANNELS.get(name.lower())
        if ch is None:
            raise InputError(f"line {line}: unknown channel {name!r} "
                             f"(expected Xposition .. Zposition, Xrotation .. Zrotation)")
        if ch in channels:
            raise InputError(f"line {line}: channel {name} listed twice")
        channels.append(ch)
    return channels


def _parse_hierarchy(lines: list[str]) -> tuple[list[_Joint], int]:
    """Joints in file order (parents first) and the index of the ``MOTION`` line."""
    motion = next((i for i, text in enumerate(lines) if text.strip().upper() == "MOTION"), None)
    if motion is None:
        raise InputError("no MOTION section")
    tokens = _Tokens(lines[:motion])
    tokens.expect("HIERARCHY")
    joints: list[_Joint] = []
    while tokens.pos < len(tokens.words):
        tokens.expect("ROOT")
        _parse_joint(tokens, joints, -1)
    if not joints:
        raise InputError(f"line {motion + 1}: MOTION without a ROOT joint before it")
    return joints, motion


def _parse_motion(lines: list[str], start: int, n_channels: int) -> tuple[float, np.ndarray]:
    """Frame time and the (T, n_channels) values of the MOTION block starting at line ``start``."""
    header: dict[str, tuple[str, int]] = {}
    i = start + 1
    while len(header) < 2 and i < len(lines):
        m = re.match(r"\s*(frames|frame\s*time)\s*:\s*(\S*)\s*$", lines[i], re.IGNORECASE)
        if m:
            header[re.sub(r"\s+", " ", m.group(1).lower())] = (m.group(2), i + 1)
        elif lines[i].strip():
            raise InputError(f"line {i + 1}: expected 'Frames:' and 'Frame Time:' after MOTION, "
                             f"got {lines[i].strip()[:40]!r}")
        i += 1
    if len(header) < 2:
        raise InputError(f"line {start + 1}: MOTION block lacks 'Frames:' or 'Frame Time:'")
    try:
        n_frames = int(header["frames"][0])
        frame_time = float(header["frame time"][0])
    except ValueError:
        raise InputError(f"line {header['frames'][1]}: bad 'Frames:' or 'Frame Time:' value") from None
    rows = [(k + 1, text.split()) for k, text in enumerate(lines[i:], start=i) if text.strip()]
    if len(rows) < n_frames:
        last = rows[-1][0] if rows else i
        raise InputError(f"line {last}: the file ends after {len(rows)} of {n_frames} frames (truncated?)")
    if len(rows) > n_frames:
        raise InputError(f"line {rows[n_frames][0]}: more frame lines than 'Frames: {n_frames}'")
    values = np.empty((n_frames, n_channels))
    for k, (line, words) in enumerate(rows):
        if len(words) != n_channels:
            raise InputError(f"line {line}: {len(words)} values, the hierarchy has {n_channels} channels")
        try:
            values[k] = [float(w) for w in words]
        except ValueError:
            raise InputError(f"line {line}: frame values must be numbers") from None
    return frame_time, values


def _parse(path: Path) -> _Bvh:
    lines = path.read_text(encoding="utf-8-sig", errors="replace").splitlines()
    try:
        joints, motion_line = _parse_hierarchy(lines)
        frame_time, values = _parse_motion(lines, motion_line, sum(len(j.channels) for j in joints))
    except InputError as err:
        raise InputError(f"{path}: {err}") from None
    return _Bvh(joints, frame_time, values)


# ---------------------------------------------------------------------------------------------------
# forward kinematics


def _forward_kinematics(joints: list[_Joint], values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T, J, 3) and rotations (T, J, 3, 3) of every joint in every frame."""
    T = values.shape[0]
    pos = np.empty((T, len(joints), 3))
    rot = np.empty((T, len(joints), 3, 3))
    col = 0
    for j, joint in enumerate(joints):
        vals = values[:, col:col + len(joint.channels)]
        col += len(joint.channels)
        trans = np.repeat(joint.offset[None], T, axis=0)
        axes, angles = "", []
        for k, (kind, axis) in enumerate(joint.channels):
            if kind == "position":
                trans[:, axis] = vals[:, k]
            else:
                axes += "XYZ"[axis]
                angles.append(vals[:, k])
        local = (Rotation.from_euler(axes, np.stack(angles, axis=1), degrees=True).as_matrix()
                 if axes else np.broadcast_to(np.eye(3), (T, 3, 3)))
        if joint.parent < 0:
            pos[:, j], rot[:, j] = trans, local
        else:
            pos[:, j] = pos[:, joint.parent] + np.einsum("tij,tj->ti", rot[:, joint.parent], trans)
            rot[:, j] = rot[:, joint.parent] @ local
    return pos, rot


# ---------------------------------------------------------------------------------------------------
# names -> canonical joints


def _words(name: str) -> list[str]:
    """``mixamorig:LeftUpLeg`` -> [left, up, leg]; ``UpperLeg_L`` -> [upper, leg, l]."""
    name = name.rsplit(":", 1)[-1]
    return [w.lower() for w in re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+", name)]


def _side_and_base(name: str) -> tuple[str | None, str]:
    words = _words(name)
    sides = {_SIDES[w] for w in words if w in _SIDES}
    base = "".join(w for w in words if w not in _SIDES)
    return (sides.pop() if len(sides) == 1 else None), base


def _descends(joints: list[_Joint], j: int, ancestor: int) -> bool:
    while j >= 0:
        j = joints[j].parent
        if j == ancestor:
            return True
    return False


def _match(joints: list[_Joint]) -> tuple[dict[str, int], int | None]:
    """Canonical name -> BVH joint index for skeleton joints, and the head's end joint if any.

    Rules in the module docstring; ``pelvis`` and the heel rule are applied by the caller.
    """
    found: dict[str, int] = {}
    info = [_side_and_base(j.name) for j in joints]
    for side in "lr":
        for chain in (*_CHAINS, ("ankle", "heel")):
            above: int | None = None
            for role in chain:
                name = f"{side}_{role}"
                if name in found:
                    above = found[name]
                    continue
                options = [(rank, j) for j, (s, base) in enumerate(info) if s == side
                           for r, rank in _ROLES.get(base, ()) if r == role and j not in found.values()
                           and (above is None or _descends(joints, j, above))]
                if options:
                    found[name] = above = min(options)[1]
    necks = [j for j, (s, base) in enumerate(info) if s is None and (base.startswith("neck")
                                                                    or base == "lowerneck")]
    necks = [j for j in necks if np.any(joints[j].offset != 0)] or necks
    if necks:
        found["neck"] = necks[0]
    heads = [j for j, (s, base) in enumerate(info) if s is None and base == "head"]
    head_end = None
    if heads:
        found["head"] = head = heads[0]
        ends = [c for c in joints[head].children if not joints[c].children
                and any(w in ("end", "top") for w in _words(joints[c].name))]
        head_end = ends[0] if ends else None
    return found, head_end


def _up_axis(pos: np.ndarray, top: list[int], feet: list[int]) -> np.ndarray:
    """Unit coordinate axis closest to the median of mean(top joints) - mean(feet) over frames."""
    v = np.nanmedian(pos[:, top].mean(axis=1) - pos[:, feet].mean(axis=1), axis=0)
    up = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    up[k] = np.sign(v[k])
    return up


def _heel(pos: np.ndarray, rot: np.ndarray, ankle: int, toe: int, up: np.ndarray) -> np.ndarray:
    """Heel track (T, 3): below the ankle at toe height in the frame f where the ankle is lowest,
    carried with the ankle frame: h(t) = a(t) + R(t) R(f)^T (-((a(f) - o(f)) . up) up)."""
    f = int(np.argmin(pos[:, ankle] @ up))
    drop = -((pos[f, ankle] - pos[f, toe]) @ up) * up
    local = rot[f, ankle].T @ drop
    return pos[:, ankle] + np.einsum("tij,j->ti", rot[:, ankle], local)


@reader(".bvh")
def read_bvh(path: Path) -> RawPose:
    """Read a BVH file as canonical joint tracks in the file's units and axes.

    Rules in the module docstring; ``meta["rules"]`` says, per canonical joint, which BVH joint
    (or rule) gave it, ``meta["unmatched_joints"]`` lists the BVH joints not used.
    """
    path = Path(path)
    bvh = _parse(path)
    pos, rot = _forward_kinematics(bvh.joints, bvh.values)
    found, head_end = _match(bvh.joints)
    tracks = {name: pos[:, j] for name, j in found.items()}
    rules = {name: bvh.joints[j].name for name, j in found.items()}
    used = set(found.values())
    if "head" in found:
        head = bvh.joints[found["head"]]
        if head.end_site is not None:
            end = pos[:, found["head"]] + np.einsum("tij,j->ti", rot[:, found["head"]], head.end_site)
            tracks["head"] = 0.5 * (tracks["head"] + end)
            rules["head"] = f"mid({head.name}, its End Site)"
        elif head_end is not None:
            tracks["head"] = 0.5 * (tracks["head"] + pos[:, head_end])
            rules["head"] = f"mid({head.name}, {bvh.joints[head_end].name})"
            used.add(head_end)
    if "l_hip" in tracks and "r_hip" in tracks:
        tracks["pelvis"] = 0.5 * (tracks["l_hip"] + tracks["r_hip"])
        rules["pelvis"] = f"mid({rules['l_hip']}, {rules['r_hip']})"
    feet = [found[n] for n in ("l_ankle", "r_ankle") if n in found]
    top = [found[n] for n in ("head", "neck", "l_shoulder", "r_shoulder") if n in found]
    for side in "lr":
        ankle, toe = found.get(f"{side}_ankle"), found.get(f"{side}_toe")
        if f"{side}_heel" in found or ankle is None or toe is None or not top:
            continue
        up = _up_axis(pos, top, feet)
        tracks[f"{side}_heel"] = _heel(pos, rot, ankle, toe, up)
        axis = f"{'+' if up.sum() > 0 else '-'}{'xyz'[int(np.argmax(np.abs(up)))]}"
        rules[f"{side}_heel"] = (f"fixed in the {bvh.joints[ankle].name} frame, below it at "
                                 f"{bvh.joints[toe].name} height where it is lowest (up {axis})")
    names = [n for n in CANONICAL_JOINTS if n in tracks]
    unmatched = [j.name for k, j in enumerate(bvh.joints) if k not in used]
    fps = 1.0 / bvh.frame_time if bvh.frame_time > 0 else None
    if fps is not None and abs(fps - round(fps)) < 1e-4 * fps:
        fps = float(round(fps))  # Frame Time is printed to ~6 digits: 0.0333333 -> 30 fps
    if fps is None:
        log.warning("%s: Frame Time %g is not positive; fps unknown", path, bvh.frame_time)
    log.info("%s: %d frames, %d BVH joints -> %s; unmatched: %s", path, len(pos), len(bvh.joints),
             ", ".join(names), ", ".join(unmatched) or "none")
    return RawPose(
        joints=np.stack([tracks[n] for n in names], axis=1), names=names, fps=fps,
        meta={"format": "bvh", "rules": {n: rules[n] for n in names}, "unmatched_joints": unmatched},
    )


# ---------------------------------------------------------------------------------------------------
# writer

# BVH joints written, parents first (depth-first, the order of the MOTION columns):
# (name, parent, canonical joint it sits on). Mixamo-style names, which retargeting tools know and
# :func:`read_bvh` maps back. "Head" sits on the neck-head line, see :func:`write_bvh`. "Spine" (on the
# pelvis) and the clavicles "LeftShoulder"/"RightShoulder" (on the neck) turn the trunk, head and shoulders
# each on its own, as refine's skeleton does, so their bones stay rigid.
_TREE: tuple[tuple[str, str | None, str], ...] = (
    ("Hips", None, "pelvis"),
    ("LeftUpLeg", "Hips", "l_hip"), ("LeftLeg", "LeftUpLeg", "l_knee"), ("LeftFoot", "LeftLeg", "l_ankle"),
    ("LeftToeBase", "LeftFoot", "l_toe"), ("LeftHeel", "LeftFoot", "l_heel"),
    ("RightUpLeg", "Hips", "r_hip"), ("RightLeg", "RightUpLeg", "r_knee"),
    ("RightFoot", "RightLeg", "r_ankle"), ("RightToeBase", "RightFoot", "r_toe"),
    ("RightHeel", "RightFoot", "r_heel"),
    ("Spine", "Hips", "pelvis"), ("Neck", "Spine", "neck"), ("Head", "Neck", "head"),
    ("LeftShoulder", "Spine", "neck"), ("LeftArm", "LeftShoulder", "l_shoulder"),
    ("LeftForeArm", "LeftArm", "l_elbow"), ("LeftHand", "LeftForeArm", "l_wrist"),
    ("RightShoulder", "Spine", "neck"), ("RightArm", "RightShoulder", "r_shoulder"),
    ("RightForeArm", "RightArm", "r_elbow"), ("RightHand", "RightForeArm", "r_wrist"),
)  # fmt: skip
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}  # metres per unit
# Rest-pose axes (left, up, forward) in the written frame, and the rotation from refine's world.
_AXES = {"y": (np.eye(3), np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])),
         "z": (np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]).T, np.eye(3))}
RIGID_TOL_M = 1e-4  # a joint whose fixed-offset FK would miss by more gets position channels
_HINGE_BLEND = 0.3  # swing reference weight in a limb's hinge axis: the bend plane rules above ~17 deg


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frame(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) with columns e1 = u/|u|, e2 = w orthogonalised, e3 = e1 x e2."""
    e1 = _unit(u)
    e2 = _unit(w - np.sum(w * e1, axis=-1, keepdims=True) * e1)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimal rotations (T, 3, 3) taking unit vector a (3,) to unit vectors b (T, 3).

    Rodrigues with k = a x b, c = a . b: R = I + [k]x + [k]x^2 / (1 + c); for b = -a, a half turn
    about an axis perpendicular to a.
    """
    k = np.cross(a, b)
    c = b @ a
    kx = np.zeros((*b.shape[:-1], 3, 3))
    kx[..., 0, 1], kx[..., 0, 2], kx[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    kx = kx - np.swapaxes(kx, -1, -2)
    opposite = 1.0 + c < 1e-9
    R = np.eye(3) + kx + kx @ kx / np.where(opposite, 1.0, 1.0 + c)[..., None, None]
    if opposite.any():
        p = _unit(np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))]))
        R[opposite] = 2.0 * np.outer(p, p) - np.eye(3)
    return R


def _limb_hinge(upper: np.ndarray, lower: np.ndarray, parent: np.ndarray, rest_bone: np.ndarray,
                rest_hinge: np.ndarray) -> np.ndarray:
    """Hinge axis (T, 3) of a two-bone limb for the twist of both bones.

    w = upper x lower + b |upper| |lower| h, where h = rest_hinge carried by the minimal rotation
    (swing) of the upper bone from its rest direction in the parent frame: the bend plane governs
    when the limb is bent, the swing reference when it is straight (b = _HINGE_BLEND).
    """
    local = np.einsum("tji,tj->ti", parent, _unit(upper))
    h = np.einsum("tij,tjk,k->ti", parent, _swing(rest_bone, local), rest_hinge)
    scale = np.linalg.norm(upper, axis=-1) * np.linalg.norm(lower, axis=-1)
    w = np.cross(upper, lower) + _HINGE_BLEND * scale[:, None] * h
    perp = w - np.sum(w * _unit(upper), axis=-1, keepdims=True) * _unit(upper)
    bad = np.linalg.norm(perp, axis=-1) < 1e-6 * scale
    w[bad] = h[bad]
    return w


def _solve(P: dict[str, np.ndarray], left: np.ndarray, up: np.ndarray, fwd: np.ndarray,
           ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """World rotations (T, 3, 3) of every written joint and rest offsets (3,) from its parent."""
    W: dict[str, np.ndarray] = {}
    offsets: dict[str, np.ndarray] = {"Hips": np.zeros(3)}

    def cluster(joint: str, u: np.ndarray, w: np.ndarray, rest_u: np.ndarray, rest_w: np.ndarray,
                children: tuple[str, ...]) -> None:
        F, F0 = _frame(u, w), _frame(rest_u, rest_w)
        W[joint] = F @ F0.T
        for c in children:  # rest offset = median child vector in the joint frame, posed at rest
            offsets[c] = F0 @ np.median(np.einsum("tji,tj->ti", F, P[c] - P[joint]), axis=0)

    def bone(joint: str, child: str, u: np.ndarray, w: np.ndarray, rest_u: np.ndarray,
             rest_w: np.ndarray) -> None:
        W[joint] = _frame(u, w) @ _frame(rest_u, rest_w).T
        offsets[child] = np.median(np.linalg.norm(u, axis=-1)) * rest_u

    shoulders = P["LeftArm"] - P["RightArm"]
    cluster("Hips", P["LeftUpLeg"] - P["RightUpLeg"], P["Neck"] - P["Hips"], left, up,
            ("LeftUpLeg", "RightUpLeg", "Spine"))
    cluster("Spine", P["Neck"] - P["Spine"], shoulders, up, left, ("Neck", "LeftShoulder", "RightShoulder"))
    cluster("Neck", P["Head"] - P["Neck"], shoulders, up, left, ("Head",))
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        hip, knee, ankle = P[f"{side}UpLeg"], P[f"{side}Leg"], P[f"{side}Foot"]
        hinge = _limb_hinge(knee - hip, ankle - knee, W["Hips"], -up, left)
        bone(f"{side}UpLeg", f"{side}Leg", knee - hip, hinge, -up, left)
        bone(f"{side}Leg", f"{side}Foot", ankle - knee, hinge, -up, left)
        toe, heel = P[f"{side}ToeBase"], P[f"{side}Heel"]
        cluster(f"{side}Foot", toe - heel, ankle - heel, fwd, up, (f"{side}ToeBase", f"{side}Heel"))
        shoulder, elbow, wrist = P[f"{side}Arm"], P[f"{side}ForeArm"], P[f"{side}Hand"]
        bone(f"{side}Shoulder", f"{side}Arm", shoulder - P[f"{side}Shoulder"], P["Neck"] - P["Spine"], s * left, up)
        hinge = _limb_hinge(elbow - shoulder, wrist - elbow, W[f"{side}Shoulder"], s * left, -s * up)
        bone(f"{side}Arm", f"{side}ForeArm", elbow - shoulder, hinge, s * left, -s * up)
        bone(f"{side}ForeArm", f"{side}Hand", wrist - elbow, hinge, s * left, -s * up)
    head_dir = _unit(P["head_top"] - P["Head"])
    W["Head"] = W["Neck"] @ _swing(up, np.einsum("tji,tj->ti", W["Neck"], head_dir))
    for name, parent, _ in _TREE:  # leaves turn with their parent
        if name not in W:
            W[name] = W[parent]  # type: ignore[index]
    return W, offsets


def write_bvh(motion: Motion, path: Path, *, units: str = "cm", up: str = "y") -> None:
    """Write a Motion as a BVH that animation tools (Blender, Maya, MotionBuilder) open.

    Frame: refine's world (metres, +Z up) is written Y-up as (x, y, z) -> (x, z, -y) (the inverse
    of the loader's (x, y, z) -> (x, -z, y)), or unrotated with ``up="z"``; lengths in ``units``
    ('m', 'cm', 'mm', 'inch').

    Hierarchy (``_TREE``): the canonical tree with root ``Hips`` at the pelvis (6 channels, OFFSET 0),
    ``Spine`` on the pelvis (OFFSET 0) carrying ``Neck`` and the clavicles ``LeftShoulder``/``RightShoulder``
    on the neck point, other joints ``Zrotation Xrotation Yrotation``. Rest pose: a T-pose facing +Z (+X
    left) for Y-up, facing -Y for Z-up, with median bone lengths; pelvis and foot keep their median shape
    (children in the joint frame). ``Head`` is placed at h - (E/2) d, d = unit(head - neck),
    E = median |head - neck|, with its End Site E along d, so that mid(Head, End Site) = head (the
    reader's rule). End Sites of toe, heel and hand stick out half their bone.

    Rotations (world frame R = F(u, w) F0^T, F = orthonormal frame from a primary vector u and a
    secondary w, F0 the same at rest; local = R_parent^T R):

    - Hips: u = l_hip - r_hip, w = neck - pelvis; Spine: u = neck - pelvis, w = l_shoulder - r_shoulder;
      Neck: u = head - neck, w = l_shoulder - r_shoulder; clavicle: u = shoulder - neck, w = neck - pelvis;
      foot: u = toe - heel, w = ankle - heel.
    - thigh, shank, upper arm, forearm: u = the bone, w = the limb's hinge axis (:func:`_limb_hinge`),
      so knee and elbow turn about one axis and the twist is stable when the limb is straight.
    - Head: the swing from the neck frame; toes, heels, hands: no rotation of their own.

    Every bone of refine's skeleton is then rigid in its parent's frame, save the heel beside the toe (the
    skeleton's foot is two bones from the ankle at a free angle). A joint that is not (a foot whose
    heel-toe distance varies, any input not fitted by refine) gets ``Xposition Yposition Zposition``
    channels too, holding its exact local offset, when fixed-offset FK would miss it by more than
    ``RIGID_TOL_M``; so the file reproduces every joint to that tolerance. Written atomically (temp file,
    then rename).
    """
    path = Path(path)
    if units not in _UNITS:
        raise InputError(f"unknown BVH units {units!r}; choose one of {', '.join(_UNITS)}")
    if up not in _AXES:
        raise InputError(f"unknown BVH up axis {up!r}; choose 'y' or 'z'")
    missing = [c for _, _, c in _TREE if c not in motion.joint_names]
    if missing:
        raise InputError(f"cannot write BVH: motion lacks joints {', '.join(missing)}")
    rest_axes, world_to_file = _AXES[up]
    left, up_axis, fwd = rest_axes.T
    scale = 1.0 / _UNITS[units]
    X = {c: scale * motion[c] @ world_to_file.T for _, _, c in _TREE}
    P = {name: X[c] for name, _, c in _TREE}
    head_len = np.median(np.linalg.norm(X["head"] - X["neck"], axis=-1))
    P["Head"] = X["head"] - 0.5 * head_len * _unit(X["head"] - X["neck"])
    P["head_top"] = X["head"] + 0.5 * head_len * _unit(X["head"] - X["neck"])
    W, offsets = _solve(P, left, up_axis, fwd)

    tol = RIGID_TOL_M * scale
    fk = {"Hips": P["Hips"]}
    columns: dict[str, list[np.ndarray]] = {"Hips": [P["Hips"]]}
    for name, parent, _ in _TREE[1:]:
        local = np.einsum("tji,tj->ti", W[parent], P[name] - fk[parent])
        if np.max(np.linalg.norm(local - offsets[name], axis=-1)) > tol:
            columns[name] = [local]
            fk[name] = P[name]
        else:
            columns[name] = []
            fk[name] = fk[parent] + W[parent] @ offsets[name]
    with warnings.catch_warnings():  # at gimbal lock the angles still compose to the right matrix
        warnings.filterwarnings("ignore", message="Gimbal lock")
        for name, parent, _ in _TREE:
            local = W[name] if parent is None else np.swapaxes(W[parent], -1, -2) @ W[name]
            angles = Rotation.from_matrix(local).as_euler("ZXY", degrees=True)
            columns[name].append(np.unwrap(angles, period=360.0, axis=0))
    values = np.concatenate([np.concatenate(columns[n], axis=1) for n, _, _ in _TREE], axis=1)
    if not np.all(np.isfinite(values)):
        raise InputError("cannot write BVH: a joint frame is undefined (collinear joints, e.g. "
                         "neck on the hip axis or heel on the toe-ankle line)")
    moving = [n for n, _, _ in _TREE[1:] if len(columns[n]) == 2]
    if moving:
        log.info("BVH %s: position channels on %s (bones not rigid within %.1f mm)", path,
                 ", ".join(moving), RIGID_TOL_M * 1e3)
    ends = {n: 0.5 * offsets[n] for n in ("LeftToeBase", "LeftHeel", "RightToeBase", "RightHeel",
                                         "LeftHand", "RightHand")}
    ends["Head"] = head_len * up_axis
    text = _hierarchy_text(offsets, ends, set(moving)) + _motion_text(values, motion.fps)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="ascii")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _hierarchy_text(offsets: dict[str, np.ndarray], ends: dict[str, np.ndarray], moving: set[str]) -> str:
    children: dict[str | None, list[str]] = {}
    for name, parent, _ in _TREE:
        children.setdefault(parent, []).append(name)
    rot = "Zrotation Xrotation Yrotation"
    lines = ["HIERARCHY"]

    def emit(name: str, depth: int) -> None:
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {_numbers(offsets[name])}")
        six = depth == 0 or name in moving
        lines.append(f"{pad}\tCHANNELS {6 if six else 3} {'Xposition Yposition Zposition ' if six else ''}{rot}")
        for child in children.get(name, []):
            emit(child, depth + 1)
        if name in ends:
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{",
                          f"{pad}\t\tOFFSET {_numbers(ends[name])}", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    emit("Hips", 0)
    return "\n".join(lines) + "\n"


def _numbers(values: np.ndarray) -> str:
    """Six decimals (1e-8 m in cm, 1e-6 degree), without "-0.000000"."""
    return " ".join(f"{v:.6f}" for v in np.round(values, 6) + 0.0)


def _motion_text(values: np.ndarray, fps: float) -> str:
    rows = "\n".join(_numbers(row) for row in values)
    return f"MOTION\nFrames: {len(values)}\nFrame Time: {1.0 / fps:.10g}\n{rows}\n"
