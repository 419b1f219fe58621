"""The benchmark suite: which inputs of a data tree (the ../shared/data layout) are run, and against which truth.

Groups, each a folder of the tree read as a user would read it:

=================  =====================================  ===========================================
group              inputs                                 truth (frame for frame)
=================  =====================================  ===========================================
forceplate         ``forceplate/*.npz`` (clean mocap)     the file itself (joints, force plates)
forceplate_noisy   ``forceplate_noisy/<trial>__<frame>``  ``forceplate/<trial>.npz``
footless           the same, read without heels and toes  ``forceplate/<trial>.npz``
                   (as H3.6M-17 or COCO-17 lack them)
mediapipe33        ``mediapipe33/<trial>.npz`` (real      ``parkour_gt/<trial>.npz``
                   MediaPipe, read as mediapipe33, 25 fps)
mocap_clean        ``mocap_clean/*.npz``                  the file itself (rule contact labels)
dance1             ``mediapipe33`` files without a        none
                   ``parkour_gt`` truth (23.976 fps)
=================  =====================================  ===========================================

``parkour_mediapipe`` (a convenience conversion) and ``monocular_notruth`` (dance1 again, already
mapped) are not run: the MediaPipe files are read from ``mediapipe33`` as a user would.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError

log = logging.getLogger(__name__)

GROUP_ORDER = ("forceplate", "forceplate_noisy", "footless", "mediapipe33", "mocap_clean", "dance1")
DESCRIPTIONS = {
    "forceplate": "clean mocap joints with force plates; truth: the file itself",
    "forceplate_noisy": "the force-plate trials with monocular-like noise (world, cam, rootrel frames); "
                        "truth: forceplate/<trial>.npz",
    "footless": "the noisy force-plate trials read without their heels and toes, as a skeleton that lacks them "
                "(H3.6M-17, COCO-17) is: the loader synthesizes them from the ankles and the figures leave them out; "
                "truth: forceplate/<trial>.npz",
    "mediapipe33": "real MediaPipe Pose estimates of parkour videos (mediapipe33, 25 fps); truth: parkour_gt",
    "mocap_clean": "clean BVH and DeepMimic clips; truth: the file itself (contacts from a height-and-speed rule)",
    "dance1": "MediaPipe Pose on the dance1 video (mediapipe33, 23.976 fps); no truth",
}
FEET = ("l_heel", "r_heel", "l_toe", "r_toe")  # the joints the footless group's inputs are read without
# Frame rates the data README gives for the MediaPipe files (the estimates themselves carry no clock).
MEDIAPIPE_FPS = 25.0
DANCE1_FPS = 23.976
# --quick: the first files (by name) of these groups.
QUICK = {"forceplate_noisy": 2, "mediapipe33": 1}


@dataclass(frozen=True)
class Case:
    """One input file, how to load it (``without``: joints of the file read as if it lacked them), and its truth
    (None: plausibility figures only)."""

    group: str
    input: Path
    truth: Path | None
    load: dict[str, Any] = field(default_factory=dict)
    without: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return self.input.stem


def _npz(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.npz")) if folder.is_dir() else []


def discover(data: Path) -> dict[str, list[Case]]:
    """Every group present in ``data`` with its cases, in :data:`GROUP_ORDER`; empty groups are left out.

    A noisy file whose truth is missing is skipped with a warning (its figures would not be comparable).
    """
    data = Path(data)
    groups: dict[str, list[Case]] = {
        "forceplate": [Case("forceplate", p, p) for p in _npz(data / "forceplate")],
        "forceplate_noisy": [],
        "footless": [],
        "mediapipe33": [],
        "mocap_clean": [Case("mocap_clean", p, p) for p in _npz(data / "mocap_clean")],
        "dance1": [],
    }
    for p in _npz(data / "forceplate_noisy"):
        truth = data / "forceplate" / f"{p.stem.split('__')[0]}.npz"
        if truth.is_file():
            groups["forceplate_noisy"].append(Case("forceplate_noisy", p, truth))
            groups["footless"].append(Case("footless", p, truth, without=FEET))
        else:
            log.warning("%s: no truth %s; skipped", p, truth)
    for p in _npz(data / "mediapipe33"):
        truth = data / "parkour_gt" / p.name
        if truth.is_file():
            groups["mediapipe33"].append(Case("mediapipe33", p, truth, {"skeleton": "mediapipe33",
                                                                          "fps": MEDIAPIPE_FPS}))
        else:
            groups["dance1"].append(Case("dance1", p, None, {"skeleton": "mediapipe33", "fps": DANCE1_FPS}))
    return {g: groups[g] for g in GROUP_ORDER if groups[g]}


def select(groups: dict[str, list[Case]], only: list[str] | None = None, quick: bool = False) -> dict[str, list[Case]]:
    """The groups named in ``only`` (all when None); with ``quick``, the first files of :data:`QUICK`'s groups."""
    if only:
        unknown = [g for g in only if g not in GROUP_ORDER]
        if unknown:
            raise InputError(f"--only: unknown group(s) {', '.join(unknown)}; groups are {', '.join(GROUP_ORDER)}")
        groups = {g: c for g, c in groups.items() if g in only}
    if quick:
        groups = {g: c[:QUICK[g]] for g, c in groups.items() if g in QUICK}
    if not groups:
        raise InputError("nothing to run: no selected group has files in the data tree")
    return groups
