"""Loader: presets, units, up axis, gaps, synthesis, on real files and synthetic variants."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import SAMPLES, shared_files

import refine
from refine.errors import InputError
from refine.inference import rotation_to_z_up
from refine.io import RawPose, motion_from_raw
from refine.skeletons import CANONICAL_JOINTS, PRESETS

WALK = SAMPLES / "walk_truth.npz"


def body_tilt_deg(motion) -> np.ndarray:
    """Per-frame angle between +Z and head minus mid-ankles."""
    v = motion["head"] - 0.5 * (motion["l_ankle"] + motion["r_ankle"])
    return np.degrees(np.arccos(v[:, 2] / np.linalg.norm(v, axis=1)))


def _kwargs(path) -> dict:
    return {"skeleton": "mediapipe33", "fps": 25} if path.parent.name == "mediapipe33" else {}


ACCEPTANCE_FILES = shared_files("raw", "*/*") + shared_files("mediapipe33") + shared_files("forceplate_noisy")


@pytest.mark.parametrize("path", ACCEPTANCE_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_shared_file_loads_upright_and_human_sized(path):
    if path.suffix == ".mot":
        pytest.skip("forces file, not poses")
    m = refine.load(path, **_kwargs(path))
    # Vaults and runs lean (the Vicon truth of kv01 leans 29 degrees in the median frame), so the
    # up axis is judged on the most upright tenth of the frames; a wrong axis gives >= 70 degrees.
    assert np.percentile(body_tilt_deg(m), 10) < 20.0
    assert 1.4 <= m.body_height() <= 2.0
    assert np.isfinite(m.joints).all()


@pytest.mark.parametrize("path", shared_files("mediapipe33"), ids=lambda p: p.name)
def test_mediapipe_lean_matches_the_vicon_truth(path):
    truth_path = path.parents[1] / "parkour_gt" / path.name
    if not truth_path.exists():
        pytest.skip("no truth for this clip")
    ours = np.median(body_tilt_deg(refine.load(path, skeleton="mediapipe33", fps=25)))
    gt = refine.load(truth_path)
    assert abs(ours - np.median(body_tilt_deg(gt))) < 10.0


def test_sample_loads_with_flags_recorded():
    m = refine.load(SAMPLES / "walk_noisy_cam.npz")
    assert m.source["up"] == "-y" and m.source["up_from"] == "inferred"
    assert m.source["units"] == "m" and m.source["units_from"] == "inferred"
    assert np.allclose(m.world_from_input[:3, :3], rotation_to_z_up("-y"))
    assert not m.root_relative
    assert refine.load(SAMPLES / "dropjump_noisy_rootrel.npz").root_relative


def _walk_raw() -> tuple[np.ndarray, float]:
    d = np.load(WALK)
    return d["joints"].astype(float), float(d["fps"])


@pytest.mark.parametrize("units,scale", [("mm", 1000.0), ("cm", 100.0), ("inch", 1 / 0.0254), ("m", 1.0)])
def test_units_are_inferred_from_body_height(units, scale):
    joints, fps = _walk_raw()
    m = motion_from_raw(RawPose(joints * scale, list(CANONICAL_JOINTS), fps))
    assert m.source["units"] == units
    assert np.allclose(m.joints, joints, atol=1e-6)


def test_millimetres_declared_as_metres_is_an_error_naming_the_fix():
    joints, fps = _walk_raw()
    with pytest.raises(InputError, match="--units mm"):
        motion_from_raw(RawPose(joints * 1000, list(CANONICAL_JOINTS), fps), units="m")


def test_a_scale_of_no_known_unit_is_an_error_giving_the_scale_to_pass():
    """A normalised estimate (MotionBERT's image-normalised joints): the error gives the --units that makes the body
    1.7 m tall, and that scale reads it so."""
    joints, fps = _walk_raw()
    height = refine.motion.estimate_height(joints, CANONICAL_JOINTS)
    raw = RawPose(joints * 0.4 / height, list(CANONICAL_JOINTS), fps)
    with pytest.raises(InputError, match=r"--units 4\.25 makes this body 1\.7 m tall"):
        motion_from_raw(raw)
    assert motion_from_raw(raw, units=4.25).body_height() == pytest.approx(1.7, rel=0.01)


@pytest.mark.parametrize("up", ["+x", "-x", "+y", "-y", "+z", "-z"])
def test_up_axis_is_inferred_for_every_signed_axis(up):
    joints, fps = _walk_raw()
    R = rotation_to_z_up(up)  # input-from-world is R.T
    m = motion_from_raw(RawPose(joints @ R, list(CANONICAL_JOINTS), fps))
    assert m.source["up"] == up
    assert np.allclose(m.joints, joints, atol=1e-6)


def test_lying_body_is_an_error_naming_up():
    """A body lying on the floor and turning about the vertical has no consistent long axis."""
    joints, fps = _walk_raw()
    joints = joints - joints[:, :1]
    lying = joints @ rotation_to_z_up("+y")  # body axis now along -y of the frame
    yaw = np.linspace(0, 2 * np.pi, len(lying), endpoint=False)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, y = lying[..., 0].copy(), lying[..., 1].copy()
    lying[..., 0], lying[..., 1] = c * x - s * y, s * x + c * y
    with pytest.raises(InputError, match="--up"):
        motion_from_raw(RawPose(lying, list(CANONICAL_JOINTS), fps))


def _to_preset(joints: np.ndarray, preset_name: str) -> np.ndarray:
    """Lay canonical joints out in a preset's order: each preset joint takes the canonical joint
    it feeds (the first such), others (eyes, spine ...) the nearest canonical stand-in."""
    preset = PRESETS[preset_name]
    out = np.zeros((len(joints), len(preset.joint_names), 3))
    feeds = {}
    for canon, names in preset.derive.items():
        for n in names:
            feeds.setdefault(n, []).append(canon)
    for k, name in enumerate(preset.joint_names):
        if name in feeds:
            src = [c for c in feeds[name] if len(preset.derive[c]) == 1] or feeds[name]
            out[:, k] = joints[:, CANONICAL_JOINTS.index(src[0])]
        else:
            out[:, k] = joints[:, CANONICAL_JOINTS.index("neck")]
    # midpoint-derived joints: keep left/right pairs symmetric about the canonical midpoint
    return out


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_presets_map_to_canonical_and_flag_what_they_lack(preset):
    joints, fps = _walk_raw()
    m = refine.io.motion_from_raw(RawPose(_to_preset(joints, preset), None, fps), skeleton=preset)
    p = PRESETS[preset]
    lacking = {c for c in CANONICAL_JOINTS if c not in p.derive}
    assert {n for n, s in zip(m.joint_names, m.synthesized, strict=True) if s} == lacking
    direct = [CANONICAL_JOINTS.index(c) for c, src in p.derive.items() if len(src) == 1]
    assert np.allclose(m.joints[:, direct], joints[:, direct], atol=1e-9)


def test_preset_names_are_recognised_without_skeleton_flag():
    joints, fps = _walk_raw()
    names = list(PRESETS["body25"].joint_names)
    m = motion_from_raw(RawPose(_to_preset(joints, "body25"), names, fps))
    assert m.source["skeleton"] == "names"
    assert not m.synthesized.any()


def test_synthesized_feet_land_near_the_real_ones():
    joints, fps = _walk_raw()
    hidden = joints.copy()
    feet = [CANONICAL_JOINTS.index(n) for n in ("l_heel", "r_heel", "l_toe", "r_toe")]
    hidden[:, feet] = np.nan
    m = motion_from_raw(RawPose(hidden, list(CANONICAL_JOINTS), fps))
    assert m.synthesized[feet].all() and (m.confidence[:, feet] == 0).all()
    err = np.linalg.norm(m.joints[:, feet] - joints[:, feet], axis=-1)
    assert np.median(err) < 0.05  # documented rule, 5 cm in the median frame


def test_short_gaps_are_interpolated_and_reported_long_ones_rejected():
    joints, fps = _walk_raw()
    j = joints.copy()
    j[40:45, CANONICAL_JOINTS.index("l_knee")] = np.nan
    m = motion_from_raw(RawPose(j, list(CANONICAL_JOINTS), fps))
    assert m.source["gaps_interpolated"] == [{"joint": "l_knee", "start": 40, "end": 45}]
    assert (m.confidence[40:45, CANONICAL_JOINTS.index("l_knee")] == 0).all()
    assert np.abs(m["l_knee"][40:45] - joints[40:45, 3]).max() < 0.03
    j[40:100, CANONICAL_JOINTS.index("l_knee")] = np.nan
    with pytest.raises(InputError, match=r"l_knee.*frames 40-99"):
        motion_from_raw(RawPose(j, list(CANONICAL_JOINTS), fps))


def test_unknown_names_list_expected_and_suggest_skeleton():
    joints, fps = _walk_raw()
    with pytest.raises(InputError, match="--skeleton"):
        motion_from_raw(RawPose(joints, [f"j{i}" for i in range(19)], fps))


def _walk_with_path_offset(offset: np.ndarray) -> RawPose:
    """The walk sample with ``offset`` (T, 3) added to every joint."""
    joints, fps = _walk_raw()
    return RawPose(joints + offset[:, None], list(CANONICAL_JOINTS), fps, units="m", up="+z")


def test_a_path_whose_feet_never_stop_is_dropped_unless_kept():
    joints, fps = _walk_raw()
    t = np.arange(len(joints)) / fps
    still = np.zeros((len(t), 3))
    walk = motion_from_raw(_walk_with_path_offset(still))
    assert not walk.root_relative and walk.source["global_path"]["kept"]
    assert walk.source["global_path"]["still_foot_speed_heights_per_s"] < 0.05
    # an estimator's depth drift of 2 m/s: the stance feet slide with it, so the path is not the body's
    drift = np.outer(t, [0.0, 2.0, 0.0])
    dropped = motion_from_raw(_walk_with_path_offset(drift))
    assert dropped.root_relative and not dropped.source["global_path"]["kept"]
    np.testing.assert_allclose(dropped["pelvis"], 0.0, atol=1e-9)
    np.testing.assert_allclose(dropped.joints - dropped["pelvis"][:, None],
                               walk.joints - walk["pelvis"][:, None], atol=1e-9)  # the body itself unchanged
    kept = motion_from_raw(_walk_with_path_offset(drift), global_path="keep")
    assert not kept.root_relative and kept.source["global_path"]["from"] == "flag"
    assert motion_from_raw(_walk_with_path_offset(still), global_path="drop").root_relative
    with pytest.raises(InputError, match="--global-path"):
        motion_from_raw(_walk_with_path_offset(still), global_path="sometimes")


def test_arrays_in_memory_are_read_as_a_file_is():
    """The sample walk's joints in millimetres with Y up (x, z, -y), named: the same Motion as the file; a
    missing rate or name, or an unknown array, is an error naming the argument to pass."""
    d = np.load(WALK)
    names = [str(n) for n in d["joint_names"]]
    moved = d["joints"][..., [0, 2, 1]] * [1.0, 1.0, -1.0] * 1000.0
    m = refine.from_arrays(moved, fps=60.0, joint_names=names)
    assert (m.source["units"], m.source["up"]) == ("mm", "+y")
    np.testing.assert_allclose(m.joints, refine.load(WALK).joints, atol=1e-9)
    with pytest.raises(InputError, match=r"pass fps=$"):
        refine.from_arrays(moved, joint_names=names)
    with pytest.raises(InputError, match=r"perhaps skeleton=evalpack19\); pass skeleton=NAME or joint_names="):
        refine.from_arrays(moved, fps=60.0)
    with pytest.raises(InputError, match="unknown array"):
        refine.from_arrays(moved, fps=60.0, joint_names=names, keypoints=np.zeros(3))
    with pytest.raises(InputError, match=r"^'joints' must have shape .* looks like 2 people"):  # a file's checks
        refine.from_arrays(np.stack([moved, moved], axis=1), fps=60.0, joint_names=names)


def test_frames_an_estimator_filled_with_zeros_are_missing_not_a_pose(caplog):
    """MediaPipe-style 'no detection' frames saved as zeros: every joint on one point. Three of them are
    interpolated from their neighbours (within 2 cm of the sample's own joints there), a second of them refused as
    a long gap; the input's other frames are untouched."""
    d = np.load(WALK)
    names = [str(n) for n in d["joint_names"]]
    zeroed = d["joints"].copy()
    zeroed[30:33] = 0.0
    m = refine.from_arrays(zeroed, fps=60.0, joint_names=names)
    assert m.source["collapsed_frames"] == [30, 31, 32] and "every joint on one point (30-32)" in caplog.text
    assert np.abs(m.joints[30:33] - refine.load(WALK).joints[30:33]).max() < 0.02
    np.testing.assert_array_equal(m.joints[:30], refine.load(WALK).joints[:30])
    pixels = np.full(zeroed.shape[:2] + (2,), 300.0)
    pixels[30:33] = 0.0  # the same frames' keypoints are the same fill
    m = refine.from_arrays(zeroed, fps=60.0, joint_names=names, image_keypoints=pixels,
                           image_size=np.array([640, 480]), intrinsics=())
    np.testing.assert_allclose(m.extras["image_joints"][30:33], 300.0)
    zeroed[30:90] = 0.0
    with pytest.raises(InputError, match="missing for 60 frames"):
        refine.from_arrays(zeroed, fps=60.0, joint_names=names)


def test_csv_and_json_round_trip(tmp_path):
    """Joints and frame rate come back (the CSV's rate from its time column, written to 6 decimals: 60 fps, where
    1 / its median step read 59.9988)."""
    m = refine.load(WALK)
    for ext in ("csv", "json", "npz"):
        out = tmp_path / f"walk.{ext}"
        refine.io.writers.write_joints(m, out)
        back = refine.load(out)
        assert np.allclose(back.joints, m.joints, atol=1e-5), ext
        assert back.fps == pytest.approx(m.fps, rel=1e-6), ext


def test_a_time_column_that_does_not_step_uniformly_is_an_error_naming_the_fix(tmp_path):
    m = refine.load(WALK)
    out = tmp_path / "walk.csv"
    refine.io.writers.write_joints(m, out)
    lines = out.read_text().splitlines()
    col = lines[0].split(",").index("time")
    jittered = [lines[0]]
    for k, line in enumerate(lines[1:]):  # every other frame 2 ms late: a webcam's timestamps
        cells = line.split(",")
        cells[col] = f"{k / m.fps + 0.002 * (k % 2):.6f}"
        jittered.append(",".join(cells))
    out.write_text("\n".join(jittered) + "\n")
    with pytest.raises(InputError, match=r"does not step uniformly \(steps 14.67 to 18.67 ms\); pass --fps"):
        refine.load(out)
    assert refine.load(out, fps=60.0).fps == 60.0


def _as_h36m(joints: np.ndarray) -> np.ndarray:
    """Canonical (T, 19, 3) joints in the H3.6M-17 order, its 'hip' the canonical pelvis (as VideoPose3D and
    MotionBERT write it: the root of a root-relative pose), spine and nose between their neighbours."""
    g = {n: joints[:, i] for i, n in enumerate(CANONICAL_JOINTS)}
    cols = [g["pelvis"], g["r_hip"], g["r_knee"], g["r_ankle"], g["l_hip"], g["l_knee"], g["l_ankle"],
            0.5 * (g["pelvis"] + g["neck"]), g["neck"], 0.5 * (g["neck"] + g["head"]), g["head"],
            g["l_shoulder"], g["l_elbow"], g["l_wrist"], g["r_shoulder"], g["r_elbow"], g["r_wrist"]]
    return np.stack(cols, axis=1)


def test_a_root_joint_of_the_skeletons_own_makes_the_input_root_relative():
    """H3.6M's 'hip' (SMPL's own pelvis alike) is the origin of a root-relative estimate, but the canonical pelvis
    is the mid-hips, which moves about it: the input must still read as root-relative (it read as a path, which
    the kinematic fit then kept: W-MPJPE 709 mm on the noisy root-relative rajagopal walk in this form). A path,
    or a joint a file fills with zeros, is not a root."""
    rootrel = refine.load(SAMPLES / "dropjump_noisy_rootrel.npz")
    j = _as_h36m(rootrel.joints)
    assert np.ptp(0.5 * (j[:, 1] + j[:, 4]), axis=0).max() > 0.01  # mid-hips moves about the root
    m = motion_from_raw(RawPose(j, None, rootrel.fps, units="m", up="+z"), skeleton="h36m17")
    assert m.root_relative and m.source["root_joint"] == "hip"
    np.testing.assert_allclose(m["pelvis"], 0.0, atol=1e-9)
    walk, fps = _walk_raw()
    with_path = motion_from_raw(RawPose(_as_h36m(walk), None, fps, units="m", up="+z"), skeleton="h36m17")
    assert not with_path.root_relative and "root_joint" not in with_path.source
    zeros = walk.copy()
    zeros[:, CANONICAL_JOINTS.index("r_wrist")] = 0.0  # a missing joint written as zeros
    assert not motion_from_raw(RawPose(zeros, list(CANONICAL_JOINTS), fps, units="m", up="+z")).root_relative


def test_run_reads_a_path_as_load_does_and_names_what_it_takes():
    """refine.run('walk.npz') is the first thing a user of the API types: it reads the file with the run's load
    options (it failed with "'str' object has no attribute 'select'"); anything else is a TypeError naming
    from_arrays."""
    config = refine.RunConfig(stages=("contacts",), load=refine.LoadConfig(up="-y"))
    by_path = refine.run(str(SAMPLES / "walk_noisy_cam.npz"), config, truth=SAMPLES / "walk_truth.npz")
    by_motion = refine.run(refine.load(SAMPLES / "walk_noisy_cam.npz", up="-y"), config,
                           truth=refine.load_truth(SAMPLES / "walk_truth.npz"))
    assert by_path.input.source["up_from"] == "flag"
    np.testing.assert_array_equal(by_path.input.joints, by_motion.input.joints)
    assert by_path.metrics["contacts"]["w_mpjpe_mm"] == by_motion.metrics["contacts"]["w_mpjpe_mm"]
    with pytest.raises(TypeError, match="from_arrays"):
        refine.run(np.zeros((30, 19, 3)))


def test_duplicate_joint_names_are_an_error_and_a_one_element_fps_is_a_number(tmp_path):
    """A name given twice (the first was taken silently, the other joint lost) is refused; fps as array([60.0]),
    as some exporters write it, is read (it was 'not a number'); an infinite value is a gap and warns of nothing
    else (the root-joint check warned of an invalid matmul)."""
    joints, fps = _walk_raw()
    names = list(CANONICAL_JOINTS)
    names[-1] = names[0]
    with pytest.raises(InputError, match="pelvis appear more than once"):
        motion_from_raw(RawPose(joints, names, fps))
    path = tmp_path / "walk.npz"
    np.savez(path, joints=joints, joint_names=np.array(CANONICAL_JOINTS), fps=np.array([fps]))
    assert refine.load(path).fps == fps
    joints[5, 0] = np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = motion_from_raw(RawPose(joints, list(CANONICAL_JOINTS), fps))
    assert np.isfinite(m.joints).all() and m.source["gaps_interpolated"][0]["joint"] == "pelvis"


def test_a_nameless_file_of_17_joints_names_both_17_joint_skeletons():
    walk, fps = _walk_raw()
    with pytest.raises(InputError, match="--skeleton h36m17 or --skeleton coco17"):
        motion_from_raw(RawPose(_as_h36m(walk), None, fps))


def test_a_bare_npy_array_reads_with_skeleton_and_fps(tmp_path):
    """MotionBERT's X3D.npy and VideoPose3D's exports are bare (T, 17, 3) arrays (it was an unsupported file type):
    read with --skeleton and --fps, which the error names; root-relative as those estimators write them."""
    rootrel = refine.load(SAMPLES / "dropjump_noisy_rootrel.npz")
    path = tmp_path / "X3D.npy"
    np.save(path, _as_h36m(rootrel.joints)[None])  # a batch of one clip
    with pytest.raises(InputError, match=r"--skeleton too.*--fps"):
        refine.load(path)
    m = refine.load(path, skeleton="h36m17", fps=rootrel.fps)
    assert m.n_frames == rootrel.n_frames and m.root_relative and m.source["format"] == "npy"


@pytest.mark.parametrize("preset,extra", [("smpl24", 21), ("smpl24", 103), ("body25", 24)])
def test_a_file_with_more_joints_than_its_skeleton_reads_the_first(preset, extra, caplog):
    """SMPL's 45 and SMPL-X's 127 joints open with the SMPL body, SPIN's 49 (VIBE) with BODY_25: --skeleton reads
    the first joints of the file (it was 'has 24 joints, the file has 45'), saying so; fewer, or a count no such
    joint set has, is an error."""
    joints, fps = _walk_raw()
    body = _to_preset(joints, preset)
    more = np.concatenate([body, np.random.default_rng(0).normal(size=(len(body), extra, 3))], axis=1)
    with caplog.at_level("WARNING"):
        m = motion_from_raw(RawPose(more, None, fps), skeleton=preset)
    assert f"first {body.shape[1]} are read as --skeleton {preset}" in caplog.text
    np.testing.assert_array_equal(m.joints, motion_from_raw(RawPose(body, None, fps), skeleton=preset).joints)
    with pytest.raises(InputError, match=f"has {body.shape[1]} joints, the file has {body.shape[1] - 1}"):
        motion_from_raw(RawPose(body[:, :-1], None, fps), skeleton=preset)
    with pytest.raises(InputError, match=f"perhaps --skeleton {preset}"):  # no names: the hint
        motion_from_raw(RawPose(more, None, fps))
    with pytest.raises(InputError, match="the file has 33"):  # MediaPipe's 33 open with no such body
        motion_from_raw(RawPose(more[:, :33], None, fps), skeleton=preset)
