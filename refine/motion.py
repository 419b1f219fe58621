"""The Motion data model: the one object every stage receives and passes on.

A Motion is joint positions in **metres**, in a right-handed world frame with **+Z up**, sampled at
a fixed ``fps``, with canonical joint names (:data:`refine.skeletons.CANONICAL_JOINTS`). It records
how it was obtained from the file (``world_from_input``, ``unit_scale``) so results can be mapped
back, and which joints were not measured but synthesized.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .errors import InputError
from .skeletons import CANONICAL_JOINTS

MIN_FRAMES = 10


@dataclass(frozen=True, eq=False)
class Motion:
    """Joint trajectories of one person.

    Attributes
    ----------
    joints : (T, J, 3) float64, metres, world frame, +Z up.
    joint_names : J canonical names.
    fps : frames per second (> 0).
    confidence : (T, J) in [0, 1]; 0 where a joint was synthesized or interpolated over a gap.
    synthesized : (J,) bool; True for joints the input lacked entirely (excluded from accuracy).
    world_from_input : (4, 4) rigid transform from the input frame, after unit scaling, to world.
    unit_scale : metres per input unit (0.001 for mm).
    root_relative : True when the input had no global path (pelvis fixed at the origin).
    source : free-form metadata (path, format, skeleton, what was inferred, gap repairs).
    extras : per-frame auxiliary arrays, e.g. ``image_keypoints`` (T, K, 2), ``image_size`` (2,).
    """

    joints: np.ndarray
    joint_names: tuple[str, ...]
    fps: float
    confidence: np.ndarray | None = None
    synthesized: np.ndarray | None = None
    world_from_input: np.ndarray = field(default_factory=lambda: np.eye(4))
    unit_scale: float = 1.0
    root_relative: bool = False
    source: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        joints = np.asarray(self.joints, dtype=np.float64)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))
        T, J = joints.shape[:2] if joints.ndim == 3 else (0, 0)
        if self.confidence is None:
            object.__setattr__(self, "confidence", np.ones((T, J)))
        if self.synthesized is None:
            object.__setattr__(self, "synthesized", np.zeros(J, dtype=bool))
        object.__setattr__(self, "confidence", np.asarray(self.confidence, dtype=np.float64))
        object.__setattr__(self, "synthesized", np.asarray(self.synthesized, dtype=bool))
        object.__setattr__(self, "world_from_input", np.asarray(self.world_from_input, dtype=np.float64))
        self.validate()

    # ----------------------------------------------------------------------------------------------
    def __repr__(self) -> str:
        kind = "root-relative" if self.root_relative else "with its path"
        return (f"Motion({self.n_frames} frames at {self.fps:g} fps ({self.duration:.2f} s), {len(self.joint_names)} "
                f"joints, {kind}, height {self.body_height():.2f} m)")

    def validate(self) -> None:
        """Raise :class:`InputError` with a fix-it hint unless the motion is usable."""
        j = self.joints
        if j.ndim != 3 or j.shape[2] != 3:
            raise InputError(f"joints must have shape (frames, joints, 3), got {j.shape}")
        T, J, _ = j.shape
        if len(self.joint_names) != J:
            raise InputError(f"{len(self.joint_names)} joint names for {J} joints")
        if len(set(self.joint_names)) != J:
            raise InputError("duplicate joint names: " + ", ".join(sorted(
                {n for n in self.joint_names if self.joint_names.count(n) > 1})))
        if T < MIN_FRAMES:
            raise InputError(f"only {T} frames; refine needs at least {MIN_FRAMES} "
                             f"(a motion shorter than {MIN_FRAMES} frames carries no dynamics)")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"fps must be a positive finite number, got {self.fps!r}; pass --fps")
        if not np.all(np.isfinite(j)):
            raise InputError("joints contain NaN or infinite values after gap repair")
        if self.confidence.shape != (T, J):
            raise InputError(f"confidence must have shape {(T, J)}, got {self.confidence.shape}")
        if self.synthesized.shape != (J,):
            raise InputError(f"synthesized must have shape {(J,)}, got {self.synthesized.shape}")
        if self.world_from_input.shape != (4, 4):
            raise InputError("world_from_input must be a 4x4 matrix")

    # ----------------------------------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return self.joints.shape[0]

    @property
    def duration(self) -> float:
        """Seconds spanned by the samples, T / fps."""
        return self.n_frames / self.fps

    @property
    def time(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} not in motion ({', '.join(self.joint_names)})") from None

    def __getitem__(self, name: str) -> np.ndarray:
        """Trajectory (T, 3) of one joint by canonical name."""
        return self.joints[:, self.index(name)]

    def select(self, names: tuple[str, ...] = CANONICAL_JOINTS) -> np.ndarray:
        return self.joints[:, [self.index(n) for n in names]]

    def measured(self) -> np.ndarray:
        """(J,) bool: joints that came from the input, not synthesized."""
        return ~self.synthesized

    def with_joints(self, joints: np.ndarray, **changes: Any) -> Motion:
        """A copy with new joint positions (same names, fps and provenance)."""
        return replace(self, joints=joints, **changes)

    def body_height(self) -> float:
        """Standing height estimate in metres from leg lengths (see :func:`estimate_height`)."""
        return estimate_height(self.joints, self.joint_names)


def median_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Median over frames of |a_t - b_t| for trajectories (T, 3), ignoring non-finite frames (NaN if none)."""
    d = np.linalg.norm(a - b, axis=-1)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if d.size else float("nan")


def _seg(joints: np.ndarray, names: tuple[str, ...], a: str, b: str) -> float:
    return median_distance(joints[:, names.index(a)], joints[:, names.index(b)])


def estimate_height(joints: np.ndarray, names: tuple[str, ...]) -> float:
    """Posture-independent standing height from leg segment lengths (same units as ``joints``).

    height = (thigh + shank) / 0.491, left/right averaged, with segment lengths as medians over
    frames (Drillis & Contini: hip joint to ankle is 0.530 H - 0.039 H). The legs are the one chain
    every supported input has; head and neck definitions vary too much between marker sets and
    estimators to be used.
    """
    leg = np.nanmean([_seg(joints, names, f"{s}_hip", f"{s}_knee") + _seg(joints, names, f"{s}_knee", f"{s}_ankle")
                      for s in "lr"])
    return float(leg / 0.491)
