"""OpenSim files: joints as a ``.trc`` of virtual markers, ground reaction forces as an external-loads
``_grf.mot`` with its ``_grf.xml`` ExternalLoads, and readers for the ``.mot`` and ``.xml``.

Frame and units. refine's world is right-handed, metres, +Z up; OpenSim's ground is Y up. The
fixed rotation R maps refine to OpenSim, (x, y, z)_osim = (x, z, -y)_refine (det R = +1); X is
forward in OpenSim only if the motion goes along refine's +x. Forces are in N, points in m (the
.trc in ``units``, mm by default as in OpenSim's examples), torques in N m, time in s from 0.

Per foot (heel + toe point forces f_h, f_t at the heel and toe joints p_h, p_t; floor plane
n . (x - q) = 0 with upward unit normal n), the equivalent wrench is written as in force-plate
files: the total force F = f_h + f_t, applied at the centre of pressure c on the floor, plus a
free moment tau n about the floor normal. With M = sum (p_i - q) x f_i the moment about q,

    c = q + (n x M) / (n . F),     tau = n . (M - (c - q) x F),

so that M - (c - q) x F = tau n: the moment's components along the floor vanish at c. With both
points on the floor, c = (f_h,n p_h + f_t,n p_t) / F_n, the normal-force-weighted point between heel
and toe. A foot bearing less than ``UNLOADED_N`` along n has c = the floor projection of
the heel-toe midpoint (no NaN, and a point that follows the foot, as in OpenSim's own files);
F and tau are written as they are (swing forces are zero), so the moment is exact up to
|c - q| UNLOADED_N there. A foot on a raised level of the floor (a box top, :meth:`Floor.support`
of its lower point) has q raised by that level along n: its centre of pressure is on the box.

Columns follow OpenSim's Gait2354 example (``subject01_walk1_grf.mot``): the right foot is
``ground_force_vx vy vz``, ``ground_force_px py pz``, ``ground_torque_x y z``; the left foot has the
prefix ``1_``. The ExternalLoads file attaches them to ``calcn_r`` and ``calcn_l``, force and point
expressed in ground. Formats: OpenSim's ``TRCFileAdapter`` (TRC; read back by
:func:`refine.io.trc.read_trc_markers`) and the Storage ``.mot`` (header lines up to ``endheader``,
``key=value`` pairs among them, then a tab-separated table whose first column is ``time``).
Numbers are written with Python's shortest round-trip repr, so a reader recovers them exactly.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..floor import Floor
from ..motion import Motion
from ..skeletons import CONTACT_POINTS
from .atomic import write_text_atomic

OSIM_FROM_REFINE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
UNLOADED_N = 1.0  # below this normal force a foot is unloaded
FEET = {"l": (CONTACT_POINTS.index("l_heel"), CONTACT_POINTS.index("l_toe")),
        "r": (CONTACT_POINTS.index("r_heel"), CONTACT_POINTS.index("r_toe"))}
PREFIX = {"r": "", "l": "1_"}  # column prefix per foot (OpenSim Gait2354 convention)
BODY = {"r": "calcn_r", "l": "calcn_l"}
FRAME_NOTE = ("OpenSim ground frame (Y up) from refine's world (+Z up): x_osim, y_osim, z_osim are x, z, -y; "
              "units s, N, m, N m")
_MM = {"mm": 1000.0, "m": 1.0}


def _num(v: float) -> str:
    return repr(float(v))


def foot_loads(forces: np.ndarray, points: np.ndarray, floor: Floor
               ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per foot ('l', 'r') the force F (T, 3), centre of pressure c (T, 3) and free moment tau (T,)
    of the heel and toe forces ``forces`` (T, 4, 3) at ``points`` (T, 4, 3), refine's frame; rules
    in the module docstring."""
    n = floor.normal / np.linalg.norm(floor.normal)
    out = {}
    for side, (h, t) in FEET.items():
        q = floor.point + floor.support(np.minimum(floor.height(points[:, h]), floor.height(points[:, t])))[:, None] * n
        F = forces[:, h] + forces[:, t]
        M = np.cross(points[:, h] - q, forces[:, h]) + np.cross(points[:, t] - q, forces[:, t])
        Fn = F @ n
        loaded = Fn > UNLOADED_N
        mid = 0.5 * (points[:, h] + points[:, t])
        rest = mid - np.outer((mid - q) @ n, n)
        c = np.where(loaded[:, None], q + np.cross(n, M) / np.where(loaded, Fn, 1.0)[:, None], rest)
        out[side] = (F, c, (M - np.cross(c - q, F)) @ n)
    return out


def grf_columns() -> list[str]:
    """The .mot column labels after ``time``: forces and points of the right then left foot, then torques."""
    cols = [f"{PREFIX[s]}ground_force_{k}{a}" for s in ("r", "l") for k in "vp" for a in "xyz"]
    return cols + [f"{PREFIX[s]}ground_torque_{a}" for s in ("r", "l") for a in "xyz"]


def write_grf_mot(path: str | Path, forces: np.ndarray, points: np.ndarray, floor: Floor, fps: float) -> None:
    """Write the per-foot force, centre of pressure and free moment as an OpenSim Storage ``.mot``."""
    path = Path(path)
    loads = foot_loads(forces, points, floor)
    n = floor.normal / np.linalg.norm(floor.normal)
    T = forces.shape[0]
    blocks = [loads[s][k] @ OSIM_FROM_REFINE.T for s in ("r", "l") for k in (0, 1)]
    blocks += [np.outer(loads[s][2], n) @ OSIM_FROM_REFINE.T for s in ("r", "l")]
    table = np.column_stack([np.arange(T) / fps, *blocks])
    header = [path.name, "version=1", f"nRows={T}", f"nColumns={table.shape[1]}", "inDegrees=yes", FRAME_NOTE,
              "endheader", "\t".join(["time", *grf_columns()])]
    rows = ("\t".join(_num(v) for v in row) for row in table)
    write_text_atomic(path, "\n".join([*header, *rows]) + "\n")


def read_mot(path: str | Path) -> tuple[dict[str, str], list[str], np.ndarray]:
    """Header key=value pairs, column labels (``time`` first) and the (nRows, nColumns) table of a .mot/.sto."""
    path = Path(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    end = next((i for i, line in enumerate(lines) if line.strip() == "endheader"), None)
    if end is None or end + 1 >= len(lines):
        raise InputError(f"{path}: not an OpenSim storage file (no 'endheader' line followed by column labels)")
    header = dict(line.strip().split("=", 1) for line in lines[:end] if "=" in line)
    labels = lines[end + 1].strip().split("\t")
    if labels[0] != "time":
        raise InputError(f"{path}: the first column must be 'time', got {labels[0]!r}")
    rows = [line.split("\t") for line in lines[end + 2:] if line.strip()]
    try:
        data = np.array(rows, dtype=float).reshape(len(rows), len(labels))
    except ValueError:
        raise InputError(f"{path}: every row must hold {len(labels)} numbers") from None
    for key, value in (("nRows", len(rows)), ("nColumns", len(labels))):
        if key in header and int(header[key]) != value:
            raise InputError(f"{path}: header says {key}={header[key]}, the table has {value}")
    return header, labels, data


def write_external_loads(path: str | Path, datafile: str) -> None:
    """Write an OpenSim 4 ExternalLoads file attaching the .mot columns to ``calcn_r`` / ``calcn_l``."""
    root = ET.Element("OpenSimDocument", Version="40000")
    loads = ET.SubElement(root, "ExternalLoads", name="externalloads")
    loads.append(ET.Comment(f" refine export: {FRAME_NOTE} "))
    objects = ET.SubElement(loads, "objects")
    for side, name in (("r", "right"), ("l", "left")):
        force = ET.SubElement(objects, "ExternalForce", name=name)
        for tag, text in (("applied_to_body", BODY[side]), ("force_expressed_in_body", "ground"),
                          ("point_expressed_in_body", "ground"),
                          ("force_identifier", f"{PREFIX[side]}ground_force_v"),
                          ("point_identifier", f"{PREFIX[side]}ground_force_p"),
                          ("torque_identifier", f"{PREFIX[side]}ground_torque_")):
            ET.SubElement(force, tag).text = text
    ET.SubElement(loads, "groups")
    ET.SubElement(loads, "datafile").text = datafile
    ET.indent(root, space="\t")
    write_text_atomic(path, '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(root, encoding="unicode")
                      + "\n")


def read_external_loads(path: str | Path) -> tuple[str, dict[str, dict[str, str]]]:
    """The datafile and, per ExternalForce name, its properties (tag -> text) of an ExternalLoads file."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"{path}: not valid XML ({exc})") from None
    loads = root.find("ExternalLoads")
    if root.tag != "OpenSimDocument" or loads is None:
        raise InputError(f"{path}: not an OpenSim ExternalLoads document")
    forces = {f.get("name", ""): {c.tag: (c.text or "").strip() for c in f}
              for f in loads.iterfind("objects/ExternalForce")}
    return (loads.findtext("datafile") or "").strip(), forces


def write_trc(motion: Motion, path: str | Path, units: str = "mm") -> None:
    """Write the joints as virtual markers (named as the joints) in OpenSim's frame, TRC layout of
    ``TRCFileAdapter``: 8 header keys, ``Frame# Time`` and one label per x, y, z triple, then data."""
    path = Path(path)
    if units not in _MM:
        raise InputError(f"TRC units must be 'mm' or 'm', got {units!r}")
    names = list(motion.joint_names)
    T, J = motion.n_frames, len(names)
    xyz = (motion.joints @ OSIM_FROM_REFINE.T * _MM[units]).reshape(T, 3 * J)
    rate = _num(motion.fps)
    lines = [f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
             f"{rate}\t{rate}\t{T}\t{J}\t{units}\t{rate}\t1\t{T}",
             "\t".join(["Frame#", "Time", *(f"{n}\t\t" for n in names)]).rstrip("\t"),
             "\t\t" + "\t".join(f"{a}{j + 1}" for j in range(J) for a in "XYZ"),
             ""]
    lines += ["\t".join([str(t + 1), _num(t / motion.fps), *map(_num, row)]) for t, row in enumerate(xyz)]
    write_text_atomic(path, "\n".join(lines) + "\n")
