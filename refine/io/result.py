"""Reading back a result.npz written by ``refine run`` (DESIGN 5)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..contacts import ContactSchedule
from ..errors import InputError
from ..floor import Floor
from ..motion import Motion
from ..phases import local_phases
from ..skeletons import CONTACT_POINTS
from .writers import FORCE_POINTS_KEY, LEVEL_KEY, PHASE_KEYS, RESULT_KEYS, SEX_KEY


@dataclass(frozen=True, eq=False)
class SavedResult:
    name: str
    motion: Motion
    contacts: ContactSchedule
    floor: Floor
    com: np.ndarray
    forces: np.ndarray | None
    force_points: np.ndarray  # (T, 4, 3) where each force acts (across the sole; a toe's may be ahead of the toe)
    mass: float
    phases: np.ndarray  # (T, 4) local motion phases of the contacts, in [0, 1)
    phase_amplitudes: np.ndarray  # (T, 4)
    sex: str = "male"  # the body model's segment table the run used


def is_result_file(path: str | Path) -> bool:
    path = Path(path)
    if path.suffix.lower() != ".npz" or not path.is_file():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            return set(RESULT_KEYS) <= set(z.files)
    except Exception:
        return False


def read_result(path: str | Path) -> SavedResult:
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception as exc:
        raise InputError(f"{path}: not a readable result.npz ({exc})") from None
    missing = set(RESULT_KEYS) - set(d)
    if missing:
        raise InputError(f"{path}: not a refine result (missing {', '.join(sorted(missing))})")
    motion = Motion(d["joints"], tuple(str(n) for n in d["joint_names"]), float(d["fps"]),
                    world_from_input=d["world_from_input"], source={"path": str(path), "format": "result"})
    forces = d["forces"] if np.any(d["forces"]) else None
    # written before force points were part of the result: the forces act at the contact points
    force_points = d[FORCE_POINTS_KEY] if FORCE_POINTS_KEY in d else motion.select(CONTACT_POINTS)
    stage = str(d["stage"])
    if set(PHASE_KEYS) <= set(d):
        phases, amplitudes = d["phases"], d["phase_amplitudes"]
    else:  # written before phases were part of the result
        phases, amplitudes = local_phases(d["contacts"], motion.fps)
    return SavedResult(stage, motion, ContactSchedule(d["contacts"], None, f"result.npz ({stage})"),
                       Floor(d["floor_normal"], d["floor_point"], "result.npz",
                             tuple(float(v) for v in d.get(LEVEL_KEY, ()))), d["com"], forces, force_points,
                       float(d["mass"]), phases, amplitudes, str(d[SEX_KEY]) if SEX_KEY in d else "male")
