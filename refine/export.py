"""Exports of a result.npz for other tools: OpenSim, BVH, and per-frame CSV / JSON tables.

=========== =========================================================================================
format      files in OUTDIR (STEM = the result file's stem, ``result`` for ``refine run``'s output)
=========== =========================================================================================
opensim     STEM.trc (joints as virtual markers, mm), STEM_grf.mot (per-foot force, centre of
            pressure, free moment), STEM_grf.xml (ExternalLoads on calcn_r / calcn_l); OpenSim's
            frame, Y up: see :mod:`refine.io.opensim`.
bvh         STEM.bvh: a hierarchy fitted to the refined joints (:func:`refine.io.bvh.write_bvh`,
            Y up, cm).
csv, json   STEM.csv / STEM.json: one row per frame, columns :func:`table_columns` (time; joints;
            contacts 0/1; contact forces and where they act; centre of mass; phases; phase amplitudes), with a header
            naming units (m, N, s) and frame (refine's world, +Z up, and the fitted floor).
=========== =========================================================================================
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import numpy as np

from .errors import InputError
from .io.atomic import write_atomic
from .io.bvh import write_bvh
from .io.opensim import write_external_loads, write_grf_mot, write_trc
from .io.result import SavedResult, read_result
from .skeletons import CONTACT_POINTS

log = logging.getLogger(__name__)
FORMATS = ("opensim", "bvh", "csv", "json")


def parse_formats(formats: str) -> tuple[str, ...]:
    """``"opensim,bvh"`` -> ('opensim', 'bvh'); an unknown name is an InputError listing the choices."""
    names = tuple(dict.fromkeys(f.strip().lower() for f in formats.split(",") if f.strip()))
    bad = [f for f in names if f not in FORMATS]
    if bad or not names:
        raise InputError(f"unknown export format {', '.join(bad) or repr(formats)}; choose from {', '.join(FORMATS)}")
    return names


def export(result: str | Path | SavedResult, fmt: str, outdir: str | Path, stem: str = "result") -> list[Path]:
    """Write ``result`` (a result.npz path or a read :class:`SavedResult`) in the comma-separated
    formats ``fmt`` into ``outdir`` (created); returns the files written. A path's stem replaces ``stem``."""
    formats = parse_formats(fmt)
    if not isinstance(result, SavedResult):
        stem = Path(result).stem
        result = read_result(result)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name in formats:
        written += _WRITERS[name](result, outdir, stem)
    log.info("exported %s", ", ".join(str(p) for p in written))
    return written


def _forces(result: SavedResult) -> np.ndarray:
    return result.forces if result.forces is not None else np.zeros((result.motion.n_frames, 4, 3))


def _opensim(result: SavedResult, outdir: Path, stem: str) -> list[Path]:
    m = result.motion
    trc, mot, xml = outdir / f"{stem}.trc", outdir / f"{stem}_grf.mot", outdir / f"{stem}_grf.xml"
    write_trc(m, trc)
    write_grf_mot(mot, _forces(result), result.force_points, result.floor, m.fps)
    write_external_loads(xml, mot.name)
    return [trc, mot, xml]


def _bvh(result: SavedResult, outdir: Path, stem: str) -> list[Path]:
    path = outdir / f"{stem}.bvh"
    write_bvh(result.motion, path)
    return [path]


def table_columns(joint_names: tuple[str, ...]) -> list[str]:
    """time, <joint>_x/y/z, contact_<point>, force_<point>_x/y/z, force_at_<point>_x/y/z (where that force acts),
    com_x/y/z, phase_<point>, phase_amplitude_<point>."""
    xyz = [f"{j}_{a}" for j in joint_names for a in "xyz"]
    forces = [f"force_{p}_{a}" for p in CONTACT_POINTS for a in "xyz"]
    force_at = [f"force_at_{p}_{a}" for p in CONTACT_POINTS for a in "xyz"]
    return (["time", *xyz, *(f"contact_{p}" for p in CONTACT_POINTS), *forces, *force_at, "com_x", "com_y", "com_z",
             *(f"phase_{p}" for p in CONTACT_POINTS), *(f"phase_amplitude_{p}" for p in CONTACT_POINTS)])


def _table(result: SavedResult) -> np.ndarray:
    m = result.motion
    T = m.n_frames
    return np.column_stack([np.arange(T) / m.fps, m.joints.reshape(T, -1), result.contacts.labels.astype(float),
                            _forces(result).reshape(T, -1), result.force_points.reshape(T, -1), result.com,
                            result.phases, result.phase_amplitudes])


def _header(result: SavedResult) -> dict:
    f = result.floor
    return {"units": {"time": "s", "position": "m", "force": "N", "phase": "cycles in [0, 1)",
                      "contact": "1 in contact, 0 not"},
            "frame": "refine world: right-handed, +Z up",
            "floor": {"normal": f.normal.tolist(), "point": f.point.tolist()},
            "fps": result.motion.fps, "mass_kg": result.mass, "stage": result.name,
            "forces": "contact forces on the body at the contact points (zero in swing or without dynamics); "
                      "force_at: where each acts (its point, moved across its foot's sole; a standing toe's also onto "
                      "the toes ahead of it)",
            "phases": "local motion phases of the contact points (Starke et al. 2020), see refine.phases"}


def _csv(result: SavedResult, outdir: Path, stem: str) -> list[Path]:
    path = outdir / f"{stem}.csv"
    head = _header(result)
    comments = [f"# refine export of {stem}: one row per frame; stage {head['stage']}, fps {head['fps']:g}, "
                f"mass {head['mass_kg']:g} kg",
                "# units: time s, positions m, forces N, phases in cycles [0, 1), contacts 1/0",
                f"# frame: {head['frame']}; floor normal {_vec(head['floor']['normal'])}, "
                f"point {_vec(head['floor']['point'])} m",
                f"# forces: {head['forces']}", f"# phases: {head['phases']}"]

    def fill(fh) -> None:
        fh.write("\n".join(comments) + "\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(table_columns(result.motion.joint_names))
        w.writerows([f"{v:.6f}" for v in row] for row in _table(result))

    write_atomic(path, fill)
    return [path]


def _vec(v: list[float]) -> str:
    return "(" + ", ".join(f"{x:.6f}" for x in v) + ")"


def _json(result: SavedResult, outdir: Path, stem: str) -> list[Path]:
    path = outdir / f"{stem}.json"
    doc = {**_header(result), "columns": table_columns(result.motion.joint_names),
           "rows": np.round(_table(result), 6).tolist()}
    write_atomic(path, lambda fh: json.dump(doc, fh))
    return [path]


_WRITERS = {"opensim": _opensim, "bvh": _bvh, "csv": _csv, "json": _json}
