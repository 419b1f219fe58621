"""BVH reader and writer: parsing, rotation orders, name rules, heel rule, real files, round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLES
from scipy.spatial.transform import Rotation

import refine
from refine.errors import InputError
from refine.io.base import read_raw
from refine.io.bvh import RIGID_TOL_M, read_bvh, write_bvh
from refine.motion import Motion
from refine.skeletons import BONES, CANONICAL_JOINTS

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
RAW = sorted((DATA / "raw" / "bvh").glob("*.bvh"))
# Units of the raw files, from mocap_clean's `notes` (CMU/cgspeed: inches / 0.45; Bandai: cm).
METRES_PER_UNIT = {"cmu_131_03": 0.0254 / 0.45, "bandai_walk_normal_002": 0.01, "bandai_run_normal_001": 0.01}
ROT = "Zrotation Xrotation Yrotation"
POS = "Xposition Yposition Zposition"


def y_up_to_z_up(p: np.ndarray, scale: float) -> np.ndarray:
    """mocap_clean's documented frame change (x, y, z) -> (x, -z, y), then to metres."""
    return scale * np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def node(name: str, offset, *children, channels: str = ROT, end=None) -> tuple:
    return name, offset, channels, children, end


def bvh_text(root: tuple, rows: np.ndarray, frame_time: float = 1 / 30) -> str:
    """A BVH file for a tree of :func:`node` tuples and (T, channels) values."""
    lines = ["HIERARCHY"]

    def emit(n: tuple, depth: int) -> None:
        name, offset, channels, children, end = n
        pad = "  " * depth
        lines.extend([f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}", f"{pad}{{",
                      f"{pad}  OFFSET {' '.join(map(str, offset))}"])
        if channels:
            lines.append(f"{pad}  CHANNELS {len(channels.split())} {channels}")
        for child in children:
            emit(child, depth + 1)
        if end is not None:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {' '.join(map(str, end))}",
                          f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit(root, 0)
    lines += ["MOTION", f"Frames: {len(rows)}", f"Frame Time: {frame_time:.7f}"]
    lines += [" ".join(f"{v:.9f}" for v in row) for row in np.atleast_2d(rows)]
    return "\n".join(lines) + "\n"


def write(tmp_path: Path, text: str, name: str = "m.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def n_channels(root: tuple) -> int:
    return len(root[2].split()) + sum(n_channels(c) for c in root[3])


# ---------------------------------------------------------------------------------------------------
# parsing and forward kinematics


def test_rotation_channels_compose_intrinsically_in_written_order(tmp_path):
    # Zrotation 90 Xrotation 90: R = Rz(90) Rx(90); Rx takes (0,0,1) to (0,-1,0), Rz that to (1,0,0).
    # The other order, Rx(90) Rz(90), would give (0,-1,0).
    leg = node("LeftUpLeg", (0, 0, 0), node("LeftLeg", (0, 0, 10), end=(0, 0, 1)), channels=f"{POS} {ROT}")
    rows = np.array([[0, 0, 0, 90, 90, 0, 0, 0, 0]])
    raw = read_bvh(write(tmp_path, bvh_text(leg, rows)))
    assert raw.names == ["l_hip", "l_knee"]
    np.testing.assert_allclose(raw.joints[0, 1], [10, 0, 0], atol=1e-9)


@pytest.mark.parametrize("orders", [("ZXY", "XYZ"), ("ZYX", "YZX")])
def test_two_channel_orders_encode_the_same_pose(tmp_path, orders):
    T = 7
    rots = Rotation.random(3 * T, random_state=1)  # hip, knee, ankle rotations per frame
    root_pos = np.random.default_rng(2).normal(size=(T, 3)) * 20
    offsets = [(0, 0, 0), (1.5, -40, 2), (0.5, -38, -1), (0, -5, 12)]
    results = []
    for order in orders:
        rot = " ".join(f"{a}rotation" for a in order)
        chain = node("LeftUpLeg", offsets[0], node("LeftLeg", offsets[1], node(
            "LeftFoot", offsets[2], node("LeftToeBase", offsets[3], channels=rot, end=(0, 0, 3)),
            channels=rot), channels=rot), channels=f"{POS} {rot}")
        angles = [rots[k * T:(k + 1) * T].as_euler(order, degrees=True) for k in range(3)]
        rows = np.concatenate([root_pos, angles[0], angles[1], angles[2], np.zeros((T, 3))], axis=1)
        results.append(read_bvh(write(tmp_path, bvh_text(chain, rows), f"{order}.bvh")))
    assert results[0].names == results[1].names == ["l_hip", "l_knee", "l_ankle", "l_toe"]
    np.testing.assert_allclose(results[0].joints, results[1].joints, atol=1e-7)
    # independent FK from the rotation matrices themselves
    R = [rots[k * T:(k + 1) * T].as_matrix() for k in range(3)]
    knee = root_pos + R[0] @ np.array(offsets[1])
    ankle = knee + R[0] @ R[1] @ np.array(offsets[2])
    toe = ankle + R[0] @ R[1] @ R[2] @ np.array(offsets[3])
    np.testing.assert_allclose(results[0].joints, np.stack([root_pos, knee, ankle, toe], axis=1),
                               atol=1e-7)


def test_position_channels_replace_the_offset_and_fps_from_frame_time(tmp_path):
    # Bandai files put position channels on every joint, with values equal to the rest offset.
    leg = node("LeftUpLeg", (100, 100, 100), node("LeftLeg", (0, -40, 0), end=(0, -1, 0),
                                                   channels=f"{POS} {ROT}"), channels=f"{POS} {ROT}")
    rows = np.array([[1, 2, 3, 0, 0, 0, 0, -41, 5, 0, 0, 0]] * 3)
    raw = read_bvh(write(tmp_path, bvh_text(leg, rows, frame_time=0.0333333)))
    np.testing.assert_allclose(raw.joints[0], [[1, 2, 3], [1, -39, 8]])
    assert raw.fps == 30.0 and raw.units is None and raw.up is None
    assert raw.meta["format"] == "bvh"


# ---------------------------------------------------------------------------------------------------
# names and rules


def rig(names: dict[str, str], prefix: str = "") -> tuple:
    """A Y-up humanoid (cm) with the given joint names; keys are roles, see below."""
    n = {k: prefix + v for k, v in names.items()}

    def leg(s: str, x: float) -> tuple:
        toe = node(n[f"toe{s}"], (0, -6, 12), end=(0, 0, 4))
        if f"foot{s}" in n:  # SMPL: ankle -> foot (toe base)
            toe = node(n[f"foot{s}"], (0, -6, 12), end=(0, 0, 4))
        return node(n[f"hip{s}"], (x, -5, 0), node(n[f"knee{s}"], (0, -42, 0), node(n[f"ankle{s}"], (0, -40, 0),
                                                                                     toe)))

    def arm(s: str, x: float) -> tuple:
        hand = node(n[f"wrist{s}"], (x * 25, 0, 0), *([node(n[f"hand{s}"], (x * 8, 0, 0), end=(x * 2, 0, 0))]
                                                     if f"hand{s}" in n else []), end=(x * 8, 0, 0))
        chain = node(n[f"shoulder{s}"], (x * 15, 0, 0), node(n[f"elbow{s}"], (x * 28, 0, 0), hand))
        return node(n[f"clavicle{s}"], (x * 3, 5, 0), chain) if f"clavicle{s}" in n else chain

    head_end = {} if "head_end" in n or "no_head_end" in n else {"end": (0, 20, 0)}
    head = node(n["head"], (0, 10, 0), *([node(n["head_end"], (0, 20, 0))] if "head_end" in n else []),
                **head_end)
    neck = node(n["neck"], (0, 8, 0), head)
    if "neck_low" in n:  # cgspeed: Neck sits on the chest with a zero offset, Neck1 above it
        neck = node(n["neck_low"], (0, 0, 0), neck)
    chest = node(n["chest"], (0, 40, 0), neck, arm("_l", 1), arm("_r", -1))
    return node(n["root"], (0, 0, 0), leg("_l", 9), leg("_r", -9), chest, channels=f"{POS} {ROT}")


MIXAMO = {"root": "Hips", "hip_l": "LeftUpLeg", "knee_l": "LeftLeg", "ankle_l": "LeftFoot",
          "toe_l": "LeftToeBase", "hip_r": "RightUpLeg", "knee_r": "RightLeg", "ankle_r": "RightFoot",
          "toe_r": "RightToeBase", "chest": "Spine2", "neck": "Neck", "head": "Head", "head_end": "HeadTop_End",
          "clavicle_l": "LeftShoulder", "shoulder_l": "LeftArm", "elbow_l": "LeftForeArm", "wrist_l": "LeftHand",
          "clavicle_r": "RightShoulder", "shoulder_r": "RightArm", "elbow_r": "RightForeArm",
          "wrist_r": "RightHand"}
SMPL = {"root": "Pelvis", "hip_l": "L_Hip", "knee_l": "L_Knee", "ankle_l": "L_Ankle", "toe_l": "unused",
        "foot_l": "L_Foot", "hip_r": "R_Hip", "knee_r": "R_Knee", "ankle_r": "R_Ankle", "toe_r": "unused",
        "foot_r": "R_Foot", "chest": "Spine3", "neck": "Neck", "head": "Head", "clavicle_l": "L_Collar",
        "shoulder_l": "L_Shoulder", "elbow_l": "L_Elbow", "wrist_l": "L_Wrist", "hand_l": "L_Hand",
        "clavicle_r": "R_Collar", "shoulder_r": "R_Shoulder", "elbow_r": "R_Elbow", "wrist_r": "R_Wrist",
        "hand_r": "R_Hand", "no_head_end": ""}
CGSPEED = {**MIXAMO, "chest": "Spine1", "neck_low": "Neck", "neck": "Neck1"}


@pytest.mark.parametrize(("names", "prefix", "expected"), [
    (MIXAMO, "mixamorig:", {"l_shoulder": "mixamorig:LeftArm", "r_wrist": "mixamorig:RightHand",
                            "l_ankle": "mixamorig:LeftFoot", "l_toe": "mixamorig:LeftToeBase",
                            "neck": "mixamorig:Neck", "head": "mid(mixamorig:Head, mixamorig:HeadTop_End)",
                            "pelvis": "mid(mixamorig:LeftUpLeg, mixamorig:RightUpLeg)"}),
    (SMPL, "", {"l_ankle": "L_Ankle", "l_toe": "L_Foot", "r_toe": "R_Foot", "l_shoulder": "L_Shoulder",
                "l_wrist": "L_Wrist", "head": "Head", "l_hip": "L_Hip"}),
    (CGSPEED, "", {"neck": "Neck1", "l_shoulder": "LeftArm", "l_wrist": "LeftHand"}),
])
def test_name_rules_for_common_rigs(tmp_path, names, prefix, expected):
    root = rig(names, prefix)
    raw = read_bvh(write(tmp_path, bvh_text(root, np.zeros((2, n_channels(root))))))
    assert raw.names == list(CANONICAL_JOINTS)
    for canonical, rule in expected.items():
        assert raw.meta["rules"][canonical] == rule
    unmatched = raw.meta["unmatched_joints"]
    assert prefix + names["chest"] in unmatched and prefix + names["root"] in unmatched
    assert all(prefix + names[k] in unmatched for k in ("clavicle_l", "clavicle_r") if k in names)
    assert "HeadTop_End" not in " ".join(unmatched)
    head = raw.joints[0, raw.names.index("head")]
    neck = raw.joints[0, raw.names.index("neck")]
    # Head is 10 above the neck; its 20 cm end (End Site or end joint) puts the head point 10 higher
    assert head[1] - neck[1] == pytest.approx(10.0 if "no_head_end" in names else 20.0)


def test_heel_is_fixed_in_the_foot_below_the_ankle_at_toe_height_where_the_ankle_is_lowest(tmp_path):
    root = rig(MIXAMO)
    T = 40
    rng = np.random.default_rng(3)
    rows = np.zeros((T, n_channels(root)))
    rows[:, 1] = 90 + 10 * np.sin(np.linspace(0, 6, T))  # root height: one frame is lowest
    foot_rot = Rotation.from_rotvec(rng.normal(size=(T, 3)) * 0.3)
    rows[:, 12:15] = foot_rot.as_euler("ZXY", degrees=True)  # LeftFoot: after 6 root + 2 x 3 channels
    raw = read_bvh(write(tmp_path, bvh_text(root, rows)))
    get = {n: raw.joints[:, raw.names.index(n)] for n in ("l_ankle", "l_heel", "l_toe")}
    f = int(np.argmin(get["l_ankle"][:, 1]))
    np.testing.assert_allclose(get["l_heel"][f, [0, 2]], get["l_ankle"][f, [0, 2]], atol=1e-9)
    assert get["l_heel"][f, 1] == pytest.approx(get["l_toe"][f, 1])
    local = np.einsum("tji,tj->ti", foot_rot.as_matrix(), get["l_heel"] - get["l_ankle"])
    np.testing.assert_allclose(local, np.repeat(local[:1], T, axis=0), atol=1e-9)
    assert "lowest (up +y)" in raw.meta["rules"]["l_heel"]


# ---------------------------------------------------------------------------------------------------
# bad files


def good_text() -> str:
    root = rig(MIXAMO)
    return bvh_text(root, np.zeros((3, n_channels(root))))


@pytest.mark.parametrize(("mangle", "message"), [
    (lambda t: t[: t.rindex("\n", 0, len(t) - 1)] + "\n", r"line \d+: the file ends after 2 of 3 frames"),
    (lambda t: t.rstrip("\n") + " 0.5\n", r"line \d+: \d+ values, the hierarchy has \d+ channels"),
    (lambda t: t.replace("Zrotation", "Wrotation", 1), r"line 5: unknown channel 'Wrotation'"),
    (lambda t: t.replace("Frames: 3", "Frames: 4"), r"the file ends after 3 of 4 frames"),
    (lambda t: t.replace("OFFSET 9 -5 0", "OFFSET 9 x 0"), r"line \d+: OFFSET must be 3 numbers"),
    (lambda t: t[: t.index("MOTION")], r"no MOTION section"),
    (lambda t: t.replace("JOINT", "JIONT", 1), r"line \d+: unexpected 'JIONT' in joint Hips"),
    (lambda t: t.rstrip("\n")[:-1] + "x\n", r"line \d+: frame values must be numbers"),
])
def test_bad_files_raise_a_one_line_input_error(tmp_path, mangle, message):
    path = write(tmp_path, mangle(good_text()))
    for read in (read_bvh, read_raw):
        with pytest.raises(InputError, match=message) as err:
            read(path)
        assert "\n" not in str(err.value) and str(path) in str(err.value)


# ---------------------------------------------------------------------------------------------------
# writer


def walking(T: int = 150, fps: float = 60.0) -> Motion:
    """Procedural walking (Z-up, metres, x forward): constant bones, rigid pelvis/neck/foot shapes."""
    t = np.arange(T) / fps
    w = 2 * np.pi * 1.0
    def rv(x=0.0, y=0.0, z=0.0) -> np.ndarray:
        return Rotation.from_rotvec(np.stack(np.broadcast_arrays(x, y, z, t)[:3], axis=-1)).as_matrix()
    pelvis_R = rv(0.05 * np.sin(w * t), 0.1, 0.15 * np.sin(w * t))
    pelvis = np.stack([1.2 * t, 0.02 * np.sin(w * t), 0.93 + 0.02 * np.sin(2 * w * t)], axis=-1)
    X: dict[str, np.ndarray] = {"pelvis": pelvis}

    def put(name: str, parent: str, R_parent: np.ndarray, offset) -> None:
        X[name] = X[parent] + R_parent @ np.asarray(offset, float)

    neck_R = pelvis_R @ rv(0.05 * np.sin(w * t + 1), 0.1, -0.2 * np.sin(w * t))
    put("neck", "pelvis", pelvis_R, (0.02, 0, 0.5))
    put("head", "neck", neck_R, (0.03, 0, 0.18))
    for side, s, phase in (("l", 1, 0.0), ("r", -1, np.pi)):
        put(f"{side}_hip", "pelvis", pelvis_R, (0, s * 0.09, 0))
        hip_R = pelvis_R @ rv(s * 0.05, 0.45 * np.sin(w * t + phase), s * 0.1 * np.cos(w * t))
        put(f"{side}_knee", f"{side}_hip", hip_R, (0, 0, -0.42))
        knee_R = hip_R @ rv(0, 0.6 * (1 - np.cos(w * t + phase)) / 2 + 0.05, 0)
        put(f"{side}_ankle", f"{side}_knee", knee_R, (0, 0, -0.40))
        ankle_R = knee_R @ rv(s * 0.1 * np.sin(w * t), -0.3 * np.sin(w * t + phase), 0)
        put(f"{side}_toe", f"{side}_ankle", ankle_R, (0.14, s * 0.01, -0.06))
        put(f"{side}_heel", f"{side}_ankle", ankle_R, (-0.05, 0, -0.07))
        put(f"{side}_shoulder", "neck", neck_R, (0, s * 0.18, -0.03))
        sh_R = neck_R @ rv(s * 0.15, -0.4 * np.sin(w * t + phase), 0.2)
        put(f"{side}_elbow", f"{side}_shoulder", sh_R, (0, 0, -0.28))
        put(f"{side}_wrist", f"{side}_elbow", sh_R @ rv(0, -0.5 - 0.3 * np.sin(w * t + phase), 0), (0, 0, -0.25))
    joints = np.stack([X[n] for n in CANONICAL_JOINTS], axis=1)
    return Motion(joints=joints, joint_names=CANONICAL_JOINTS, fps=fps)


def read_back(path: Path, motion: Motion, scale: float, yup: bool) -> np.ndarray:
    raw = read_bvh(path)
    assert raw.names == list(motion.joint_names) and raw.fps == motion.fps
    return y_up_to_z_up(raw.joints, scale) if yup else scale * raw.joints


def test_round_trip_of_a_synthetic_walk_is_exact_with_rotation_channels_only(tmp_path):
    motion = walking()
    path = tmp_path / "walk.bvh"
    write_bvh(motion, path)
    err = np.linalg.norm(read_back(path, motion, 0.01, yup=True) - motion.joints, axis=-1)
    assert err.max() < 1e-3
    text = path.read_text()
    assert text.count("CHANNELS 6") == 1 and text.count("CHANNELS 3") == 21  # rigid: rotations suffice
    assert "ROOT Hips" in text and "JOINT LeftUpLeg" in text
    assert not [p.name for p in tmp_path.iterdir() if p.name != "walk.bvh"]  # no temp file left
    # up="z", metres: the file is refine's world frame itself
    write_bvh(motion, path, units="m", up="z")
    err_z = np.linalg.norm(read_back(path, motion, 1.0, yup=False) - motion.joints, axis=-1)
    assert err_z.max() < 1e-3


def test_writer_offsets_are_median_bone_lengths_in_a_t_pose(tmp_path):
    motion = walking()
    path = tmp_path / "walk.bvh"
    write_bvh(motion, path, units="cm")
    lines = path.read_text().splitlines()
    offset = {lines[i].split()[1]: np.array(lines[i + 2].split()[1:], float)
              for i in range(len(lines)) if lines[i].strip().startswith("JOINT")}
    np.testing.assert_allclose(offset["LeftLeg"], [0, -42, 0], atol=1e-5)  # thigh straight down
    np.testing.assert_allclose(offset["LeftForeArm"], [28, 0, 0], atol=1e-5)  # left arm along +X
    np.testing.assert_allclose(offset["RightHand"], [-25, 0, 0], atol=1e-5)
    assert offset["LeftUpLeg"][0] == pytest.approx(9.0) and offset["RightUpLeg"][0] == pytest.approx(-9.0)


def test_writer_rejects_what_it_cannot_write(tmp_path):
    motion = walking()
    keep = [n for n in CANONICAL_JOINTS if n != "l_heel"]
    partial = Motion(joints=motion.select(tuple(keep)), joint_names=keep, fps=motion.fps)
    path = tmp_path / "x.bvh"
    path.write_text("old")
    with pytest.raises(InputError, match="lacks joints l_heel"):
        write_bvh(partial, path)
    with pytest.raises(InputError, match="units"):
        write_bvh(motion, path, units="furlong")
    with pytest.raises(InputError, match="up axis"):
        write_bvh(motion, path, up="x")
    assert path.read_text() == "old"


# ---------------------------------------------------------------------------------------------------
# real files (../shared/data)


@pytest.mark.parametrize("path", RAW, ids=[p.stem for p in RAW])
def test_raw_bvh_matches_mocap_clean(path):
    clean_path = DATA / "mocap_clean" / f"{path.stem}.npz"
    if not clean_path.exists():
        pytest.skip(f"{clean_path} absent")
    raw = read_bvh(path)
    clean = np.load(clean_path)
    assert raw.names == [str(n) for n in clean["joint_names"]] == list(CANONICAL_JOINTS)
    assert raw.fps in (30.0, 120.0)
    joints = y_up_to_z_up(raw.joints, METRES_PER_UNIT[path.stem])
    truth = clean["joints"].astype(np.float64)
    if float(clean["fps"]) == raw.fps:  # Bandai: same frames
        assert joints.shape == truth.shape
        assert np.abs(joints - truth).max() < 1e-5  # float32 storage
        return
    # CMU: 120 fps resampled to 100 fps; compare bone lengths, the first frame, and all frames
    # linearly resampled (mocap_clean was interpolated differently, which moves joints < 1 mm)
    t = np.arange(len(joints)) / raw.fps
    resampled = np.stack([[np.interp(clean["time"], t, joints[:, j, k]) for k in range(3)]
                          for j in range(joints.shape[1])]).transpose(2, 0, 1)
    index = {n: i for i, n in enumerate(raw.names)}

    def bones(x: np.ndarray) -> np.ndarray:
        return np.array([np.median(np.linalg.norm(x[:, index[a]] - x[:, index[b]], axis=-1)) for a, b in BONES])

    assert np.abs(bones(joints) - bones(truth)).max() < 1e-4
    assert np.linalg.norm(joints[0] - truth[0], axis=-1).max() < 1.5e-3
    assert np.sqrt(np.mean(np.sum((resampled - truth) ** 2, axis=-1))) < 1e-3


@pytest.mark.parametrize("path", RAW, ids=[p.stem for p in RAW])
def test_round_trip_of_real_bvh_through_the_writer_is_below_a_millimetre(tmp_path, path):
    raw = read_bvh(path)
    motion = Motion(joints=y_up_to_z_up(raw.joints, METRES_PER_UNIT[path.stem]), joint_names=raw.names,
                    fps=raw.fps)
    out = tmp_path / path.name
    write_bvh(motion, out)
    err = np.linalg.norm(read_back(out, motion, 0.01, yup=True) - motion.joints, axis=-1)
    assert err.max() < 1e-3
    assert err.max() < RIGID_TOL_M + 1e-6  # every joint within the writer's rigidity tolerance


def test_a_fitted_skeleton_needs_position_channels_on_its_feet_only(tmp_path):
    """refine's skeleton turns trunk, head and each shoulder on its own (ball joints with constant bones); the
    Spine and clavicle joints give each a rotation, so only the foot (heel and toe at a free angle from the
    ankle) keeps position channels. Hips framing the trunk and Neck carrying head and arms gave Neck, Head and
    both arms position channels on every fitted result."""
    fit = refine.run(SAMPLES / "walk_noisy_world.npz", refine.RunConfig(stages=("contacts", "kinematics")))
    motion = fit.final.motion
    path = tmp_path / "fit.bvh"
    write_bvh(motion, path)
    lines = path.read_text().splitlines()
    six = {lines[i].split()[1] for i in range(len(lines) - 3)
           if lines[i].split()[:1] in (["ROOT"], ["JOINT"]) and "CHANNELS 6" in lines[i + 3]}
    assert six <= {"Hips", "LeftToeBase", "LeftHeel", "RightToeBase", "RightHeel"}, six
    err = np.linalg.norm(read_back(path, motion, 0.01, yup=True) - motion.joints, axis=-1)
    assert err.max() < 1e-3
