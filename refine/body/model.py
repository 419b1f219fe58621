"""Per-subject articulated rigid-body model in MuJoCo, scaled from bone lengths and a body mass.

Reference pose (all joint coordinates zero): standing upright with the arms hanging, facing +x,
+y to the subject's left, +z up, heels and toes on z = 0. Every body frame is then aligned with
the world and each segment lies along one body axis: trunk and head along +z, arms and legs
along -z from their proximal joint, the foot along +x from heel to toe (the ankle above that
line). The longitudinal axis of each segment's inertia is therefore a body axis, the transverse
(medio-lateral) axis is y and the sagittal axis the remaining one (x, or z for the foot).

Segments and de Leva rows (:mod:`refine.body.deleva`), with the canonical joints as landmarks:

- pelvis (root, free joint): ``Lower trunk`` (OMPH-MIDH), MIDH = the pelvis joint (mid-hips).
- torso (ball ``lumbar`` at OMPH): ``Upper trunk`` + ``Middle trunk`` stacked (SUPR-OMPH), with the
  neck joint taken as SUPR. The trunk (pelvis-neck) is split at the length ratios of
  :func:`~refine.body.deleva.trunk_fractions`, which places OMPH, the lumbar joint.
- head (ball ``neck`` at the neck joint): ``Head 2`` (VERT-CERV). Most inputs put the head joint at
  ear level (mid-ears) or the head centre, about half way from C7 to the vertex, so the segment is
  taken as twice the neck-head distance and its CM (0.50 of VERT-CERV) lands at the head joint.
  (``Head``, VERT-MIDG, would need the jaw angle, which no input has.)
- upper arms (ball at the shoulders), forearms (hinge ``*_elbow``, flexion only), hands (welded
  beyond the wrist): ``Upper arm``, ``Forearm`` and ``Hand 2`` (WJC-DAC3, wrist to finger tip). No
  input has a hand point: hand length = forearm length x 0.108 / 0.146 (Drillis & Contini's
  wrist-fingertip and elbow-wrist fractions of stature; the tables carry no lengths).
- thighs (ball at the hips), shanks (hinge ``*_knee``, flexion only), feet (ball at the ankles):
  ``Thigh``, ``Shank`` and ``Foot`` (HEEL-TTIP). The canonical toe is the forefoot point, not the
  toe tip, so the foot segment is taken as heel-toe; its CM then sits ~1-2 cm proximal of de
  Leva's, negligible for a 1.4 % segment.

Segment mass = table fraction / :func:`~refine.body.deleva.mass_normaliser` x body mass (they sum
to the body mass exactly); CM on the segment axis at the table fraction from the origin landmark;
principal inertia ``m (rg L)^2`` about the CM. Joint limits (deg): knee and elbow 0..150 flexion;
ball joints limit the total rotation angle from the reference pose: lumbar 75, neck 80, shoulder
170, hip 140, ankle 70. Geoms are capsules for rendering only: no collisions
(contype/conaffinity 0), no mass (``inertiafromgeom="false"``, every body has an ``<inertial>``).
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ..errors import InputError
from ..skeletons import BONES, CANONICAL_JOINTS, CONTACT_POINTS, mirror
from . import deleva
from .deleva import SegmentParams

log = logging.getLogger(__name__)

FOOT_BONES: tuple[tuple[str, str], ...] = (("l_heel", "l_toe"), ("r_heel", "r_toe"))
HAND_PER_FOREARM = 0.108 / 0.146
HINGE_AXES = {"elbow": (0.0, -1.0, 0.0), "knee": (0.0, 1.0, 0.0)}  # positive angle = flexion
HINGE_RANGE_DEG = (0.0, 150.0)
BALL_LIMIT_DEG = {"lumbar": 75.0, "neck": 80.0, "shoulder": 170.0, "hip": 140.0, "ankle": 70.0}
# Capsule radius / segment length, for rendering only.
GEOM_RADIUS = {"pelvis": 0.8, "torso": 0.55, "head": 0.45, "upper_arm": 0.16, "forearm": 0.15, "hand": 0.2,
               "thigh": 0.14, "shank": 0.11, "foot": 0.12}
CONTACT_BODIES = {"l_heel": "l_foot", "l_toe": "l_foot", "r_heel": "r_foot", "r_toe": "r_foot"}


def bone_key(parent: str, child: str) -> str:
    """Key of one bone in a bone-length dict: ``"l_hip-l_knee"``."""
    return f"{parent}-{child}"


def estimate_bone_lengths(joints: np.ndarray, names: Sequence[str]) -> dict[str, float]:
    """Robust, left/right symmetric bone lengths (same units as ``joints``).

    For each bone of :data:`~refine.skeletons.BONES` and the heel-toe foot length: the median over
    frames of the finite joint distances; a sided bone then gets the mean of its left and right
    medians (the one side's when the other is absent). NaN where no frame has both joints.
    Synthesized joints count like measured ones (they were built from proportions).
    """
    joints = np.asarray(joints, dtype=np.float64)
    names = list(names)
    medians: dict[tuple[str, str], float] = {}
    for a, b in BONES + FOOT_BONES:
        d = (np.linalg.norm(joints[:, names.index(a)] - joints[:, names.index(b)], axis=-1)
             if a in names and b in names else np.array([]))
        d = d[np.isfinite(d)]
        medians[a, b] = float(np.median(d)) if d.size else float("nan")
    lengths: dict[str, float] = {}
    for (a, b), value in medians.items():
        pair = np.array([value, medians[mirror(a), mirror(b)]])
        pair = pair[np.isfinite(pair)]
        lengths[bone_key(a, b)] = float(np.mean(pair)) if pair.size else float("nan")
    return lengths


def _required_lengths(bone_lengths: dict[str, float]) -> dict[str, float]:
    keys = [bone_key(a, b) for a, b in BONES + FOOT_BONES]
    bad = [k for k in keys if not (np.isfinite(bone_lengths.get(k, np.nan)) and bone_lengths[k] > 0)]
    if bad:
        raise InputError(f"bone lengths missing or not positive: {', '.join(bad)} "
                         "(the body model needs every canonical bone; synthesize missing joints first)")
    return {k: float(bone_lengths[k]) for k in keys}


def _vec(v: Sequence[float]) -> str:
    return " ".join(repr(float(x)) for x in v)


def _segment(parent: ET.Element, name: str, pos: Sequence[float], row: SegmentParams, mass: float,
             length: float, com: Sequence[float], long_axis: int = 2) -> ET.Element:
    """A ``<body>`` with its ``<inertial>``: ``mass``, CM at ``com``, diag inertia m (rg L)^2.

    The transverse axis is y; the longitudinal axis is ``long_axis`` (2 = z, or 0 = x for the foot)
    and the sagittal axis the third.
    """
    body = ET.SubElement(parent, "body", name=name, pos=_vec(pos))
    rg = np.empty(3)
    rg[1], rg[long_axis], rg[2 - long_axis] = row.rg_trans, row.rg_long, row.rg_sag
    ET.SubElement(body, "inertial", pos=_vec(com), mass=repr(float(mass)),
                  diaginertia=_vec(mass * (rg * length) ** 2))
    return body


def _capsule(body: ET.Element, a: Sequence[float], b: Sequence[float], radius: float) -> None:
    ET.SubElement(body, "geom", type="capsule", fromto=_vec([*a, *b]), size=f"{radius:.4g}")


def _site(body: ET.Element, name: str, pos: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
    ET.SubElement(body, "site", name=name, pos=_vec(pos))


def _ball(body: ET.Element, name: str, limit: str) -> None:
    ET.SubElement(body, "joint", name=name, type="ball", limited="true", range=f"0 {BALL_LIMIT_DEG[limit]:g}")


def _hinge(body: ET.Element, name: str, kind: str) -> None:
    ET.SubElement(body, "joint", name=name, type="hinge", axis=_vec(HINGE_AXES[kind]), limited="true",
                  range=_vec(HINGE_RANGE_DEG))


def _foot_triangle(heel: float, toe: float, foot: float, side: str) -> tuple[float, float]:
    """(back, height) of the heel relative to the ankle from ankle-heel, ankle-toe, heel-toe lengths.

    Heel at (-back, 0, -height), toe at (foot - back, 0, -height): back = (f^2 + h^2 - t^2) / 2f.
    """
    back = (foot**2 + heel**2 - toe**2) / (2 * foot)
    if heel**2 <= back**2:
        log.warning("%s foot lengths (ankle-heel %.3f, ankle-toe %.3f, heel-toe %.3f) are not a triangle; "
                    "ankle put on the heel-toe line", side, heel, toe, foot)
    return back, float(np.sqrt(max(heel**2 - back**2, 0.0)))


def build_mjcf(bone_lengths: dict[str, float], mass: float = 70.0, sex: str = "male") -> str:
    """MJCF text of the body model (see the module docstring for segments, frames and limits)."""
    if not (np.isfinite(mass) and mass > 0):
        raise InputError(f"body mass must be a positive number of kg, got {mass!r}")
    sex = deleva.check_sex(sex)
    L = _required_lengths(bone_lengths)
    rows = deleva.table(sex)
    scale = mass / deleva.mass_normaliser(sex)

    def seg(parent: ET.Element, name: str, pos: Sequence[float], row: SegmentParams, length: float,
            com: Sequence[float] | None = None, long_axis: int = 2) -> ET.Element:
        """Segment hanging from its origin along -z unless ``com`` is given."""
        com = [0.0, 0.0, -row.com * length] if com is None else com
        return _segment(parent, name, pos, row, row.mass * scale, length, com, long_axis)

    root = ET.Element("mujoco", model=f"refine_body_{sex}_{mass:.1f}kg")
    ET.SubElement(root, "compiler", angle="degree", inertiafromgeom="false")
    ET.SubElement(root, "option", gravity="0 0 -9.81")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0", rgba="0.7 0.6 0.5 1")
    ET.SubElement(default, "site", size="0.015", rgba="0.9 0.2 0.2 1")
    world = ET.SubElement(root, "worldbody")

    def bone(a: str, b: str) -> float:
        return L[bone_key(a, b)]

    feet = {s: _foot_triangle(bone(f"{s}_ankle", f"{s}_heel"), bone(f"{s}_ankle", f"{s}_toe"),
                              bone(f"{s}_heel", f"{s}_toe"), s) for s in "lr"}
    stand = bone("l_hip", "l_knee") + bone("l_knee", "l_ankle") + feet["l"][1]
    upper, middle, lower = (f * bone("pelvis", "neck") for f in deleva.trunk_fractions(sex))
    chest = deleva.stack([(rows["Upper trunk"], upper), (rows["Middle trunk"], middle)], "Torso")
    neck_z = upper + middle
    head_row, head_len = rows["Head 2"], 2 * bone("neck", "head")
    hip_y = {"l": bone("pelvis", "l_hip"), "r": -bone("pelvis", "r_hip")}
    shoulder_y = {"l": bone("neck", "l_shoulder"), "r": -bone("neck", "r_shoulder")}

    pelvis_row = rows["Lower trunk"]
    pelvis = seg(world, "pelvis", [0, 0, stand], pelvis_row, lower, [0, 0, (1 - pelvis_row.com) * lower])
    ET.SubElement(pelvis, "freejoint", name="root")
    radius = GEOM_RADIUS["pelvis"] * (hip_y["l"] - hip_y["r"]) / 2
    _capsule(pelvis, [0, hip_y["l"], 0], [0, hip_y["r"], 0], radius)
    _site(pelvis, "pelvis")

    torso = seg(pelvis, "torso", [0, 0, lower], chest, neck_z, [0, 0, (1 - chest.com) * neck_z])
    _ball(torso, "lumbar", "lumbar")
    radius = GEOM_RADIUS["torso"] * (shoulder_y["l"] - shoulder_y["r"]) / 2
    _capsule(torso, [0, 0, 0], [0, 0, neck_z - radius], radius)
    _capsule(torso, [0, shoulder_y["l"], neck_z], [0, shoulder_y["r"], neck_z], 0.3 * radius)

    head = seg(torso, "head", [0, 0, neck_z], head_row, head_len, [0, 0, (1 - head_row.com) * head_len])
    _ball(head, "neck", "neck")
    ET.SubElement(head, "geom", type="sphere", pos=_vec([0, 0, head_len / 2]),
                  size=f"{GEOM_RADIUS['head'] * head_len / 2:.4g}")
    _site(head, "neck")
    _site(head, "head", [0, 0, head_len / 2])

    for s in "lr":
        chain = [  # body, parent joint (name, kind), de Leva row, length, site at the body origin
            ("upper_arm", ("shoulder", "ball"), "Upper arm", bone(f"{s}_shoulder", f"{s}_elbow"), "shoulder"),
            ("forearm", ("elbow", "hinge"), "Forearm", bone(f"{s}_elbow", f"{s}_wrist"), "elbow"),
            ("hand", None, "Hand 2", HAND_PER_FOREARM * bone(f"{s}_elbow", f"{s}_wrist"), "wrist"),
        ]
        _chain(seg, torso, [0, shoulder_y[s], neck_z], s, chain, rows)
        chain = [
            ("thigh", ("hip", "ball"), "Thigh", bone(f"{s}_hip", f"{s}_knee"), "hip"),
            ("shank", ("knee", "hinge"), "Shank", bone(f"{s}_knee", f"{s}_ankle"), "knee"),
        ]
        shank = _chain(seg, pelvis, [0, hip_y[s], 0], s, chain, rows)
        back, height = feet[s]
        foot_len = bone(f"{s}_heel", f"{s}_toe")
        heel, toe = [-back, 0, -height], [foot_len - back, 0, -height]
        foot = seg(shank, f"{s}_foot", [0, 0, -bone(f"{s}_knee", f"{s}_ankle")], rows["Foot"], foot_len,
                   [-back + rows["Foot"].com * foot_len, 0, -height], long_axis=0)
        _ball(foot, f"{s}_ankle", "ankle")
        _capsule(foot, heel, toe, GEOM_RADIUS["foot"] * foot_len)
        _site(foot, f"{s}_ankle")
        _site(foot, f"{s}_heel", heel)
        _site(foot, f"{s}_toe", toe)

    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _chain(seg: Callable[..., ET.Element], parent: ET.Element, pos: Sequence[float], side: str,
           links: list[tuple[str, tuple[str, str] | None, str, float, str]], rows: dict[str, SegmentParams],
           ) -> ET.Element:
    """Bodies hanging one below the other along -z; returns the last."""
    for name, joint, row, length, site in links:
        body = seg(parent, f"{side}_{name}", pos, rows[row], length)
        if joint is not None:
            (_ball if joint[1] == "ball" else _hinge)(body, f"{side}_{joint[0]}", joint[0])
        _capsule(body, [0, 0, 0], [0, 0, -length], GEOM_RADIUS[name] * length)
        _site(body, f"{side}_{site}")
        parent, pos = body, [0, 0, -length]
    return parent


@dataclass(eq=False)
class BodyModel:
    """A compiled per-subject body model and whole-body quantities over pose sequences.

    ``qpos`` arguments are (T, nq) (or one (nq,) pose): the free root joint (position of the
    pelvis joint, world; quaternion w x y z), then ball quaternions and hinge angles (rad) in tree
    order; :func:`refine.body.qpos_from_joints` makes them from joint positions. Every method loops
    over frames with one :class:`mujoco.MjData`.
    """

    mj_model: mujoco.MjModel = field(repr=False)
    xml: str = field(repr=False)
    mass: float
    bone_lengths: dict[str, float]
    sex: str = "male"
    _data: mujoco.MjData = field(init=False, repr=False)

    def __post_init__(self) -> None:
        m = self.mj_model
        self._data = mujoco.MjData(m)
        self._root = m.body("pelvis").id
        self._sites = np.array([m.site(n).id for n in CANONICAL_JOINTS])
        self._contact_sites = np.array([m.site(n).id for n in CONTACT_POINTS])
        self._contact_bodies = [m.body(CONTACT_BODIES[n]).id for n in CONTACT_POINTS]

    @classmethod
    def build(cls, bone_lengths: dict[str, float], mass: float = 70.0, sex: str = "male") -> BodyModel:
        """Model from bone lengths (metres, keys from :func:`bone_key`) and body mass (kg)."""
        xml = build_mjcf(bone_lengths, mass, sex)
        body = cls(mujoco.MjModel.from_xml_string(xml), xml, float(mass), dict(bone_lengths),
                   deleva.check_sex(sex))
        log.debug("body model: %s, %.1f kg, %d bodies, nq=%d", body.sex, body.mass, body.mj_model.nbody - 1,
                  body.nq)
        return body

    # ----------------------------------------------------------------------------------------------
    @property
    def nq(self) -> int:
        return int(self.mj_model.nq)

    @property
    def nv(self) -> int:
        return int(self.mj_model.nv)

    @property
    def site_names(self) -> tuple[str, ...]:
        """Names of the rows of :meth:`site_positions`: the canonical joints, in canonical order."""
        return CANONICAL_JOINTS

    def _poses(self, qpos: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
        if q.ndim != 2 or q.shape[1] != self.nq:
            raise InputError(f"qpos must have shape (frames, {self.nq}), got {np.shape(qpos)}")
        return q

    def _kinematics(self, q: np.ndarray) -> mujoco.MjData:
        d = self._data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.mj_model, d)
        mujoco.mj_comPos(self.mj_model, d)
        return d

    # ----------------------------------------------------------------------------------------------
    def site_positions(self, qpos: np.ndarray) -> np.ndarray:
        """(T, 19, 3) world positions of the sites named :attr:`site_names`."""
        return np.stack([self._kinematics(q).site_xpos[self._sites] for q in self._poses(qpos)])

    def com(self, qpos: np.ndarray) -> np.ndarray:
        """(T, 3) whole-body centre of mass: ``subtree_com`` of the root body."""
        return np.stack([self._kinematics(q).subtree_com[self._root].copy() for q in self._poses(qpos)])

    def composite_inertia(self, qpos: np.ndarray) -> np.ndarray:
        """(T, 3, 3) whole-body inertia tensor about the whole-body COM, world axes.

        MuJoCo's ``mj_crb`` sums the bodies' com-based inertias ``cinert`` into ``crb``; com-based
        quantities use world-aligned axes and, as reference point, the ``subtree_com`` of the
        tree's root body, which for our single tree is the whole-body COM. ``crb[root]`` is then
        (Ixx, Iyy, Izz, Ixy, Ixz, Iyz, m c, m) with c = 0: each body contributes
        R_i diag(I_i) R_i^T + m_i (|r_i|^2 E - r_i r_i^T), r_i = xipos_i - COM.
        """
        out = []
        for q in self._poses(qpos):
            d = self._kinematics(q)
            mujoco.mj_crb(self.mj_model, d)
            xx, yy, zz, xy, xz, yz = d.crb[self._root, :6]
            out.append([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        return np.array(out)

    def segment_table(self) -> dict[str, dict[str, np.ndarray | float]]:
        """Per body: ``mass`` (kg), ``com`` (3,) CM in the body frame (m), ``inertia`` (3,) diag (kg m^2)."""
        m = self.mj_model
        return {m.body(i).name: {"mass": float(m.body_mass[i]), "com": m.body_ipos[i].copy(),
                                 "inertia": m.body_inertia[i].copy()} for i in range(1, m.nbody)}

    def to_xml(self, path: str | Path) -> Path:
        """Write the MJCF to ``path``; returns the path."""
        path = Path(path)
        path.write_text(self.xml, encoding="utf-8")
        return path

    def _velocities(self, q: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
        """qvel, qacc (T, nv) by central differences on the configuration manifold (see
        :meth:`inverse_dynamics`)."""
        if len(q) < 3:
            raise InputError("velocities need at least 3 frames")
        if not (np.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be positive, got {fps!r}")
        v_half = np.empty((len(q) - 1, self.nv))
        for t in range(len(q) - 1):
            mujoco.mj_differentiatePos(self.mj_model, v_half[t], 1.0 / fps, q[t], q[t + 1])
        qvel = np.concatenate([v_half[:1], 0.5 * (v_half[1:] + v_half[:-1]), v_half[-1:]])
        qacc = np.diff(v_half, axis=0) * fps
        return qvel, np.concatenate([qacc[:1], qacc, qacc[-1:]])

    def angular_momentum(self, qpos: np.ndarray, fps: float) -> np.ndarray:
        """(T, 3) whole-body angular momentum about the whole-body COM, world frame (kg m^2/s):
        MuJoCo's ``subtree_angmom`` of the root, L = sum_i [R_i I_i R_i^T w_i + m_i (x_i - c) x v_i],
        with qvel from :meth:`_velocities`."""
        q = self._poses(qpos)
        qvel, _ = self._velocities(q, fps)
        m, d = self.mj_model, self._data
        out = np.empty((len(q), 3))
        for t in range(len(q)):
            d.qpos[:], d.qvel[:] = q[t], qvel[t]
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            mujoco.mj_subtreeVel(m, d)
            out[t] = d.subtree_angmom[self._root]
        return out

    # ----------------------------------------------------------------------------------------------
    def inverse_dynamics(self, qpos: np.ndarray, fps: float, contact_forces: np.ndarray | None = None,
                         contact_points: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Generalized forces that reproduce the motion, given external contact forces.

        qvel and qacc are central differences on the configuration manifold
        (``mj_differentiatePos``): with v_t+1/2 = (q_t+1 (-) q_t) fps, qvel_t = (v_t-1/2 + v_t+1/2)/2
        and qacc_t = (v_t+1/2 - v_t-1/2) fps (edge frames copy their neighbour's qacc and use the
        one-sided velocity). ``mj_inverse`` (constraints disabled: no limit forces) gives the total
        generalized force M qacc + c(q, qvel) the motion needs; it ignores ``xfrc_applied``, so the
        contact forces are mapped with ``mj_applyFT`` (J_p^T f for force f at world point p on its
        foot body) and subtracted: residual = qfrc_inverse - sum_i J_i^T f_i.

        Parameters
        ----------
        contact_forces : (T, 4, 3) world-frame forces (N) on the contact points
            :data:`~refine.skeletons.CONTACT_POINTS`, each acting on its foot body; None = no contact.
        contact_points : (T, 4, 3) world points where they act (e.g. a centre of pressure);
            None = the model's contact sites.

        Returns
        -------
        dict with ``root_residual`` (T, 6): the force (N) and torque (N m) about the whole-body COM,
        world frame, that the free joint would have to supply (MuJoCo's free-joint generalized
        force is the world-frame force and the torque about the pelvis origin in pelvis axes; it is
        rotated to world and moved to the COM: tau_c = R tau_o + (p_o - c) x F); ``joint_torques``
        (T, nv - 6) for the other joints (ball joints: child-frame torque; hinges: about the
        axis); ``qvel``, ``qacc`` (T, nv).
        """
        q = self._poses(qpos)
        T, m, d = len(q), self.mj_model, self._data
        qvel, qacc = self._velocities(q, fps)
        forces = np.zeros((T, 4, 3)) if contact_forces is None else np.asarray(contact_forces, float)
        contact_points = None if contact_points is None else np.asarray(contact_points, float)
        for name, arr in (("contact_forces", forces), ("contact_points", contact_points)):
            if arr is not None and (np.shape(arr) != (T, 4, 3) or not np.all(np.isfinite(arr))):
                raise InputError(f"{name} must be finite with shape {(T, 4, 3)}, got {np.shape(arr)}")

        residual = np.empty((T, self.nv))
        root_torque = np.empty((T, 3))
        flags = m.opt.disableflags
        m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        try:
            for t in range(T):
                d.qpos[:], d.qvel[:], d.qacc[:] = q[t], qvel[t], qacc[t]
                mujoco.mj_inverse(m, d)
                external = np.zeros(self.nv)
                points = d.site_xpos[self._contact_sites] if contact_points is None else contact_points[t]
                for i, body in enumerate(self._contact_bodies):
                    mujoco.mj_applyFT(m, d, forces[t, i], np.zeros(3), points[i], body, external)
                residual[t] = d.qfrc_inverse - external
                offset = d.xpos[self._root] - d.subtree_com[self._root]
                rotation = d.xmat[self._root].reshape(3, 3)
                root_torque[t] = rotation @ residual[t, 3:6] + np.cross(offset, residual[t, :3])
        finally:
            m.opt.disableflags = flags
        return {"root_residual": np.concatenate([residual[:, :3], root_torque], axis=1),
                "joint_torques": residual[:, 6:], "qvel": qvel, "qacc": qacc}
