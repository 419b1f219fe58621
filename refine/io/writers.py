"""Writers: result.npz (DESIGN 5), and joints as npz / json / csv."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..motion import Motion
from ..phases import local_phases
from ..skeletons import CONTACT_POINTS
from .atomic import atomic_path, write_atomic

if TYPE_CHECKING:
    from ..pipeline import Result

RESULT_KEYS = ("joints", "joint_names", "fps", "contact_names", "contacts", "forces", "com", "floor_normal",
               "floor_point", "mass", "world_from_input", "stage")
PHASE_KEYS = ("phases", "phase_amplitudes")  # written by this version; optional when reading
LEVEL_KEY = "floor_levels"  # raised levels of the floor (m above it); optional when reading
FORCE_POINTS_KEY = "force_points"  # where each force acts (T, 4, 3); optional when reading (then at the points)
SEX_KEY = "sex"  # the body model's segment table ("male", "female"); optional when reading (then "male")


def result_arrays(result: Result) -> dict[str, np.ndarray]:
    """The keys of DESIGN 5 for the last successful stage, plus the local motion phases of its contacts."""
    out = result.final
    m = out.motion
    forces = out.forces if out.forces is not None else np.zeros((m.n_frames, 4, 3))
    force_points = out.force_points if out.force_points is not None else m.select(CONTACT_POINTS)
    phases, amplitudes = local_phases(out.contacts.labels, m.fps)
    return {
        "joints": m.joints.astype(np.float64),
        "joint_names": np.array(m.joint_names),
        "fps": np.float64(m.fps),
        "contact_names": np.array(CONTACT_POINTS),
        "contacts": out.contacts.labels.astype(bool),
        "forces": np.asarray(forces, dtype=np.float64),
        FORCE_POINTS_KEY: np.asarray(force_points, dtype=np.float64),
        "com": np.asarray(out.com, dtype=np.float64),
        "floor_normal": out.floor.normal.astype(np.float64),
        "floor_point": out.floor.point.astype(np.float64),
        LEVEL_KEY: np.asarray(out.floor.levels, dtype=np.float64),
        "mass": np.float64(result.mass),
        SEX_KEY: np.array(result.config.sex),
        "world_from_input": m.world_from_input.astype(np.float64),
        "stage": np.array(out.name),
        "phases": phases,
        "phase_amplitudes": amplitudes,
    }


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def write_result_npz(result: Result, path: str | Path) -> None:
    write_npz(path, result_arrays(result))


def write_joints(motion: Motion, path: str | Path) -> None:
    """Joints (metres, +Z up, canonical names) as .npz, .json or .csv by extension."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".npz":
        write_npz(path, {"joints": motion.joints, "joint_names": np.array(motion.joint_names),
                         "fps": np.float64(motion.fps), "units": np.array("m"), "up": np.array("+z")})
    elif ext == ".json":
        doc = {"joint_names": list(motion.joint_names), "fps": motion.fps, "units": "m", "up": "+z",
               "joints": np.round(motion.joints, 6).tolist()}
        write_atomic(path, lambda fh: json.dump(doc, fh))
    elif ext == ".csv":
        def fill(fh) -> None:
            w = csv.writer(fh)
            w.writerow(["frame", "time"] + [f"{n}_{a}" for n in motion.joint_names for a in "xyz"])
            for t in range(motion.n_frames):
                w.writerow([t, f"{t / motion.fps:.6f}"] + [f"{v:.6f}" for v in motion.joints[t].ravel()])
        write_atomic(path, fill)
    else:
        raise InputError(f"cannot write joints as {ext!r}; use .npz, .json or .csv")
