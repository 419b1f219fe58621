"""Canonical joint names and skeleton presets.

Every stage works on the canonical 19-joint set below (DESIGN 2). A *preset* maps the names or the
column order of a common convention onto it; joints a preset lacks are synthesized later by
:mod:`refine.synthesis` and flagged.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from dataclasses import dataclass, field

from .errors import InputError

CANONICAL_JOINTS: tuple[str, ...] = (
    "pelvis", "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle", "l_heel", "r_heel",
    "l_toe", "r_toe", "neck", "head", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow",
    "l_wrist", "r_wrist",
)
CONTACT_POINTS: tuple[str, ...] = ("l_heel", "l_toe", "r_heel", "r_toe")

# (parent, child) pairs of the canonical tree; pelvis is the root.
BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "l_hip"), ("pelvis", "r_hip"), ("l_hip", "l_knee"), ("r_hip", "r_knee"),
    ("l_knee", "l_ankle"), ("r_knee", "r_ankle"), ("l_ankle", "l_heel"), ("r_ankle", "r_heel"),
    ("l_ankle", "l_toe"), ("r_ankle", "r_toe"), ("pelvis", "neck"), ("neck", "head"),
    ("neck", "l_shoulder"), ("neck", "r_shoulder"), ("l_shoulder", "l_elbow"),
    ("r_shoulder", "r_elbow"), ("l_elbow", "l_wrist"), ("r_elbow", "r_wrist"),
)


def mirror(name: str) -> str:
    """``l_knee`` <-> ``r_knee``; names without a side are returned unchanged."""
    if name.startswith("l_"):
        return "r_" + name[2:]
    if name.startswith("r_"):
        return "l_" + name[2:]
    return name


@dataclass(frozen=True)
class Source:
    """How one canonical joint is obtained from a preset's columns: the mean of ``indices``."""

    indices: tuple[int, ...]


@dataclass(frozen=True)
class Preset:
    """A skeleton convention: its joint names in file order and how canonical joints derive from them.

    ``derive`` maps a canonical name to the preset's joint names averaged to make it (one name for
    a direct copy, two for a midpoint, e.g. pelvis = mid-hips). Canonical joints not in ``derive``
    are absent in this convention and get synthesized.
    """

    name: str
    joint_names: tuple[str, ...]
    derive: dict[str, tuple[str, ...]]
    description: str = ""
    aliases: dict[str, str] = field(default_factory=dict)

    def sources(self) -> dict[str, Source]:
        index = {n: i for i, n in enumerate(self.joint_names)}
        return {c: Source(tuple(index[n] for n in names)) for c, names in self.derive.items()}


def _derive(**pairs: tuple[str, ...] | str) -> dict[str, tuple[str, ...]]:
    """``l_knee="left_knee", pelvis=("left_hip", "right_hip")`` -> canonical name -> source names."""
    return {key: (val,) if isinstance(val, str) else tuple(val) for key, val in pairs.items()}


MEDIAPIPE33 = Preset(
    "mediapipe33",
    (
        "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
        "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
        "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
        "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip",
        "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel",
        "right_heel", "left_foot_index", "right_foot_index",
    ),
    _derive(
        pelvis=("left_hip", "right_hip"), l_hip="left_hip", r_hip="right_hip",
        l_knee="left_knee", r_knee="right_knee", l_ankle="left_ankle", r_ankle="right_ankle",
        l_heel="left_heel", r_heel="right_heel", l_toe="left_foot_index", r_toe="right_foot_index",
        neck=("left_shoulder", "right_shoulder"), head=("left_ear", "right_ear"),
        l_shoulder="left_shoulder", r_shoulder="right_shoulder", l_elbow="left_elbow",
        r_elbow="right_elbow", l_wrist="left_wrist", r_wrist="right_wrist",
    ),
    "MediaPipe Pose / BlazePose, 33 landmarks (world or image landmarks). Head = mid-ears.",
)

SMPL24 = Preset(
    "smpl24",
    (
        "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
        "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
        "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
        "left_wrist", "right_wrist", "left_hand", "right_hand",
    ),
    _derive(
        pelvis=("left_hip", "right_hip"), l_hip="left_hip", r_hip="right_hip",
        l_knee="left_knee", r_knee="right_knee", l_ankle="left_ankle", r_ankle="right_ankle",
        l_toe="left_foot", r_toe="right_foot", neck="neck", head="head",
        l_shoulder="left_shoulder", r_shoulder="right_shoulder", l_elbow="left_elbow",
        r_elbow="right_elbow", l_wrist="left_wrist", r_wrist="right_wrist",
    ),
    "SMPL / SMPL-H body joints (24; the first 22 are SMPL-X's body). Toe = SMPL 'foot' (toe base); "
    "pelvis = mid-hips (SMPL's own pelvis joint sits higher); heels synthesized.",
)

H36M17 = Preset(
    "h36m17",
    (
        "hip", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle",
        "spine", "thorax", "neck_nose", "head_top", "left_shoulder", "left_elbow", "left_wrist",
        "right_shoulder", "right_elbow", "right_wrist",
    ),
    _derive(
        pelvis=("left_hip", "right_hip"), l_hip="left_hip", r_hip="right_hip",
        l_knee="left_knee", r_knee="right_knee", l_ankle="left_ankle", r_ankle="right_ankle",
        neck="thorax", head=("neck_nose", "head_top"), l_shoulder="left_shoulder",
        r_shoulder="right_shoulder", l_elbow="left_elbow", r_elbow="right_elbow",
        l_wrist="left_wrist", r_wrist="right_wrist",
    ),
    "Human3.6M 17 joints (VideoPose3D / MotionBERT order). No feet: heels and toes synthesized.",
)

COCO17 = Preset(
    "coco17",
    (
        "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
        "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
        "left_knee", "right_knee", "left_ankle", "right_ankle",
    ),
    _derive(
        pelvis=("left_hip", "right_hip"), l_hip="left_hip", r_hip="right_hip",
        l_knee="left_knee", r_knee="right_knee", l_ankle="left_ankle", r_ankle="right_ankle",
        neck=("left_shoulder", "right_shoulder"), head=("left_ear", "right_ear"),
        l_shoulder="left_shoulder", r_shoulder="right_shoulder", l_elbow="left_elbow",
        r_elbow="right_elbow", l_wrist="left_wrist", r_wrist="right_wrist",
    ),
    "COCO 17 keypoints (lifted to 3D). No feet: heels and toes synthesized.",
)

BODY25 = Preset(
    "body25",
    (
        "nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder",
        "left_elbow", "left_wrist", "mid_hip", "right_hip", "right_knee", "right_ankle",
        "left_hip", "left_knee", "left_ankle", "right_eye", "left_eye", "right_ear", "left_ear",
        "left_big_toe", "left_small_toe", "left_heel", "right_big_toe", "right_small_toe",
        "right_heel",
    ),
    _derive(
        pelvis=("left_hip", "right_hip"), l_hip="left_hip", r_hip="right_hip",
        l_knee="left_knee", r_knee="right_knee", l_ankle="left_ankle", r_ankle="right_ankle",
        l_heel="left_heel", r_heel="right_heel", l_toe=("left_big_toe", "left_small_toe"),
        r_toe=("right_big_toe", "right_small_toe"), neck="neck", head=("left_ear", "right_ear"),
        l_shoulder="left_shoulder", r_shoulder="right_shoulder", l_elbow="left_elbow",
        r_elbow="right_elbow", l_wrist="left_wrist", r_wrist="right_wrist",
    ),
    "OpenPose BODY_25. Toe = mid(big toe, small toe).",
)

EVALPACK19 = Preset(
    "evalpack19",
    CANONICAL_JOINTS,
    {c: (c,) for c in CANONICAL_JOINTS},
    "The 19 canonical names of refine and ../shared/data, in that order.",
)

PRESETS: dict[str, Preset] = {p.name: p for p in (MEDIAPIPE33, SMPL24, H36M17, COCO17, BODY25, EVALPACK19)}
PRESET_ALIASES = {"mediapipe": "mediapipe33", "blazepose": "mediapipe33", "smpl": "smpl24",
                  "smplx": "smpl24", "h36m": "h36m17", "coco": "coco17", "openpose": "body25",
                  "canonical": "evalpack19", "refine": "evalpack19"}

# Spellings seen in files for canonical names (lower-cased, separators removed before lookup).
NAME_ALIASES: dict[str, str] = {
    "hips": "pelvis", "midhip": "pelvis", "root": "pelvis", "hip": "pelvis",
    "leftupleg": "l_hip", "rightupleg": "r_hip", "lefthip": "l_hip", "righthip": "r_hip",
    "leftleg": "l_knee", "rightleg": "r_knee", "leftknee": "l_knee", "rightknee": "r_knee",
    "leftfoot": "l_ankle", "rightfoot": "r_ankle", "leftankle": "l_ankle", "rightankle": "r_ankle",
    "lefttoebase": "l_toe", "righttoebase": "r_toe", "lefttoe": "l_toe", "righttoe": "r_toe",
    "leftfootindex": "l_toe", "rightfootindex": "r_toe", "leftheel": "l_heel", "rightheel": "r_heel",
    "leftshoulder": "l_shoulder", "rightshoulder": "r_shoulder", "leftarm": "l_shoulder",
    "rightarm": "r_shoulder", "leftforearm": "l_elbow", "rightforearm": "r_elbow",
    "leftelbow": "l_elbow", "rightelbow": "r_elbow", "lefthand": "l_wrist", "righthand": "r_wrist",
    "leftwrist": "l_wrist", "rightwrist": "r_wrist", "neck": "neck", "head": "head",
}


def normalize_name(name: str) -> str:
    return "".join(ch for ch in name.lower() if ch.isalnum())


def get_preset(name: str) -> Preset:
    key = PRESET_ALIASES.get(name.lower(), name.lower())
    if key not in PRESETS:
        raise InputError(f"unknown skeleton {name!r}; choose one of: {', '.join(PRESETS)}")
    return PRESETS[key]


def resolve_names(names: Sequence[str]) -> dict[str, Source]:
    """Map a file's joint names onto canonical joints.

    Tries, in order: canonical names (or their aliases) and each preset's names. Returns the
    mapping with the most canonical joints. Raises :class:`InputError` listing what was expected
    when fewer than the legs and pelvis can be found.
    """
    names = [str(n) for n in names]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"joint name(s) {', '.join(twice)} appear more than once in joint_names: which column is "
                         "which joint is ambiguous; give each joint its own name")
    candidates: list[dict[str, Source]] = []
    direct: dict[str, Source] = {}
    canon_norm = {normalize_name(c): c for c in CANONICAL_JOINTS}
    for i, n in enumerate(names):
        key = normalize_name(n)
        c = canon_norm.get(key) or NAME_ALIASES.get(key)
        if c is not None and c not in direct:
            direct[c] = Source((i,))
    candidates.append(direct)
    lowered = [n.lower() for n in names]
    for preset in PRESETS.values():
        wanted = {n for group in preset.derive.values() for n in group}
        if wanted <= set(lowered) or sum(w in lowered for w in wanted) >= 0.8 * len(wanted):
            index = {n: i for i, n in enumerate(lowered)}
            candidates.append({c: Source(tuple(index[n] for n in g)) for c, g in preset.derive.items()
                               if all(n in index for n in g)})
    best = max(candidates, key=len)
    if "pelvis" not in best and "l_hip" in best and "r_hip" in best:
        best["pelvis"] = Source(best["l_hip"].indices + best["r_hip"].indices)
    required = {"l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle"}
    if not required <= best.keys():
        unknown = [n for n in names if normalize_name(n) not in canon_norm and normalize_name(n) not in NAME_ALIASES]
        hint = ""
        if unknown:
            close = difflib.get_close_matches(unknown[0], list(CANONICAL_JOINTS), n=1)
            hint = f" (e.g. {unknown[0]!r}" + (f", did you mean {close[0]!r}?)" if close else ")")
        raise InputError(
            f"unrecognised joint names{hint}: expected refine's canonical names "
            f"({', '.join(CANONICAL_JOINTS)}) or one of the presets' names; "
            f"missing {', '.join(sorted(required - best.keys()))}. "
            f"Pass --skeleton {{{','.join(PRESETS)}}} if the joints are in a preset's order."
        )
    return best
