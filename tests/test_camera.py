"""The image term: the pinhole camera, the intrinsics the loader reads or assumes, fits pulled onto keypoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import SAMPLES, shared_path
from synthetic import synthetic_walk

import refine
from refine.body import body_and_com
from refine.config import RunConfig
from refine.contacts.features import has_image
from refine.errors import InputError
from refine.io import RawPose, motion_from_raw
from refine.kinematics import KinematicsConfig
from refine.kinematics.camera import Camera, bearings_of, camera_of
from refine.metrics import compute_metrics, load_truth
from refine.noise import NoiseConfig, add_monocular_noise, to_raw
from refine.report import metrics_document, report_html

LOOK_ALONG_X = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # camera x right, y down, z = +X
K = np.array([1000.0, 1100.0, 640.0, 360.0])


def test_projection_is_the_pinhole_and_its_jacobian_its_derivative():
    camera = Camera(LOOK_ALONG_X, np.array([0.1, -0.2, 4.0]), K)
    x = np.random.default_rng(0).normal(size=(5, 3))
    pix, seen = camera.project(x)
    p = x @ LOOK_ALONG_X.T + camera.translation
    np.testing.assert_allclose(pix, K[:2] * p[:, :2] / p[:, 2:] + K[2:])
    assert seen.all()
    h = 1e-6
    for i in range(3):
        e = np.eye(3)[i] * h
        numeric = (camera.project(x + e)[0] - camera.project(x - e)[0]) / (2 * h)
        np.testing.assert_allclose(camera.jacobian(x)[..., i], numeric, rtol=1e-6, atol=1e-6)
    behind = np.array([[-5.0, 0.0, 0.0]])  # 1 m behind the camera
    assert not camera.project(behind)[1].any() and not camera.jacobian(behind).any()


def test_a_static_camera_translation_is_recovered_from_the_keypoints_and_a_known_one_is_kept():
    walk, _ = synthetic_walk(30.0, seconds=2.0)
    truth = Camera(LOOK_ALONG_X, np.array([0.3, -0.9, 5.0]), K, fixed=False)
    uv = truth.project(walk.joints)[0]
    guess = dataclasses.replace(truth, translation=np.zeros(3))
    fitted = guess.fitted_to(walk.joints, uv, np.ones(walk.joints.shape[:2]))
    np.testing.assert_allclose(fitted.translation, truth.translation, atol=1e-6)
    assert fitted.error_px(walk.joints, uv, np.ones(walk.joints.shape[:2])) < 1e-6
    fixed = dataclasses.replace(guess, fixed=True)
    assert fixed.fitted_to(walk.joints, uv, np.ones(walk.joints.shape[:2])) is fixed


def _raw_with_keypoints(**extras) -> RawPose:
    walk = refine.load(SAMPLES / "walk_noisy_cam.npz")
    cam = walk.joints @ walk.world_from_input[:3, :3]  # back to the file's camera axes
    uv = 1000.0 * cam[..., :2] / cam[..., 2:] + np.array([640.0, 360.0])
    return RawPose(cam, list(walk.joint_names), walk.fps, extras={"image_keypoints": uv, **extras})


def test_the_loader_reads_intrinsics_in_every_form_and_refuses_bad_ones():
    k = np.array([[1000.0, 0, 640], [0, 1010.0, 360], [0, 0, 1]])
    m = motion_from_raw(_raw_with_keypoints(intrinsics=k))
    np.testing.assert_allclose(m.extras["intrinsics"], [1000, 1010, 640, 360])
    assert m.source["intrinsics_from"] == "file"
    m = motion_from_raw(_raw_with_keypoints(image_size=np.array([1280, 720])), intrinsics=(900.0,))
    np.testing.assert_allclose(m.extras["intrinsics"], [900, 900, 640, 360])
    assert m.source["intrinsics_from"] == "flag"
    camera = camera_of(m)
    assert camera.fixed and np.allclose(camera.rotation, m.world_from_input[:3, :3].T)
    assert "intrinsics" not in motion_from_raw(_raw_with_keypoints(intrinsics=k), intrinsics=()).extras
    with pytest.raises(InputError, match="image_size"):
        motion_from_raw(_raw_with_keypoints(), intrinsics=(900.0,))
    with pytest.raises(InputError, match="3x3 matrix"):
        motion_from_raw(_raw_with_keypoints(intrinsics=np.ones(2)))
    with pytest.raises(InputError, match="positive"):
        motion_from_raw(_raw_with_keypoints(), intrinsics=(-900.0, 900.0, 640.0, 360.0))
    raw = _raw_with_keypoints(image_size=np.array([1280, 720]))
    normalised = dataclasses.replace(raw, extras={"image_keypoints": raw.extras["image_keypoints"] / [1280, 720]})
    with pytest.raises(InputError, match="normalised"):
        motion_from_raw(normalised, intrinsics=(900.0, 900.0, 640.0, 360.0))


def test_normalised_keypoints_are_scaled_even_when_some_lie_far_outside_the_image():
    raw = _raw_with_keypoints(image_size=np.array([1280, 720]))
    uv = raw.extras["image_keypoints"] / [1280, 720]
    uv[:3, :2] = 40.0  # a few points (behind the camera, say) project far away
    m = motion_from_raw(dataclasses.replace(raw, extras={**raw.extras, "image_keypoints": uv}), intrinsics=(1000.0,))
    np.testing.assert_allclose(m.extras["image_joints"][10:], raw.extras["image_keypoints"][10:])


def test_frames_the_pose_estimator_lost_are_filled_in_the_image_keypoints_too():
    """A few frames without a detection (NaN in the joints and the keypoints, as mediapipe33/mu02 has) are
    interpolated in both: a hole in the keypoints would switch the clip's image cues off altogether."""
    raw = _raw_with_keypoints()
    joints, uv = raw.joints.copy(), raw.extras["image_keypoints"].copy()
    joints[20:23], uv[20:23] = np.nan, np.nan
    m = motion_from_raw(dataclasses.replace(raw, joints=joints, extras={"image_keypoints": uv}))
    img = m.extras["image_joints"]
    assert np.isfinite(img).all() and has_image(m)
    np.testing.assert_allclose(img[21], 0.5 * (uv[19] + uv[23]), atol=1e-9)  # midway through the gap 20-22
    np.testing.assert_allclose(img[:20], raw.extras["image_keypoints"][:20])


def test_mediapipe_landmarks_get_an_assumed_camera_unless_one_is_given_or_refused():
    path = shared_path("mediapipe33", "kv01_PKLP.npz")
    m = refine.load(path, skeleton="mediapipe33", fps=25)
    w, h = m.extras["image_size"]
    np.testing.assert_allclose(m.extras["intrinsics"], [np.hypot(w, h), np.hypot(w, h), w / 2, h / 2])
    assert m.source["intrinsics_from"].startswith("assumed")
    assert refine.load(path, skeleton="mediapipe33", fps=25, intrinsics=(800.0,)).source["intrinsics_from"] == "flag"
    assert camera_of(refine.load(path, skeleton="mediapipe33", fps=25, intrinsics=())) is None


def _run_against_truth(frame: str, with_camera: bool) -> tuple[dict, dict]:
    """Contacts and kinematics on the sample walk under ``frame`` noise with keypoints of the clean joints (3 px);
    with or without the camera's intrinsics (and without a camera-frame input's bearings, so that the keypoints are
    weighed against no image term at all). Returns the metrics and the kinematic report."""
    clean = refine.load(SAMPLES / "walk_truth.npz")
    raw = to_raw(add_monocular_noise(clean, frame, 4, NoiseConfig(image_from="clean")))
    if not with_camera:
        raw = dataclasses.replace(raw, extras={k: v for k, v in raw.extras.items() if k != "intrinsics"})
    motion = motion_from_raw(raw)
    truth = load_truth(SAMPLES / "walk_truth.npz")
    config = dataclasses.replace(RunConfig(), stages=("contacts", "kinematics"),
                                 kinematics=KinematicsConfig(bearings=False))
    out = refine.run(motion, config, truth).final
    metrics = compute_metrics(out.motion, out.floor, out.contacts, out.com, 70.0, None, truth, config.thresholds)
    return metrics, out.solver


@pytest.mark.parametrize(("frame", "error"), [("cam", "w_mpjpe_mm"), ("rootrel", "w_mpjpe_sim_mm")])
def test_keypoints_of_a_known_camera_pull_the_fit_towards_the_truth(frame, error):
    without, plain = _run_against_truth(frame, False)
    with_, report = _run_against_truth(frame, True)
    assert "image" not in plain and report["image"]["reprojection_px"] < 8.0  # 3 px of 2-D noise, 19 joints
    assert report["image"]["camera_translation_from"] == ("the input frame" if frame == "cam" else
                                                          "fitted to the keypoints")
    assert with_[error] < 0.95 * without[error]  # measured: cam 47.1 -> 42.5 mm, rootrel 43.3 -> 23.5
    for key in ("penetration_pct", "skate_pct", "float_pct"):
        assert with_[key] <= 2.0


def test_keypoints_the_joints_do_not_project_onto_are_refused_with_a_warning(caplog):
    """World-frame joints given a camera-frame input's keypoints and intrinsics: the term is off, and says why."""
    clean = refine.load(SAMPLES / "walk_truth.npz")
    seen = add_monocular_noise(clean, "cam", 4, NoiseConfig(image_from="clean")).extras
    raw = to_raw(add_monocular_noise(clean, "world", 4))
    keys = ("image_keypoints", "image_size", "intrinsics")
    wrong = motion_from_raw(dataclasses.replace(raw, extras={**raw.extras, **{k: seen[k] for k in keys}}))
    config = dataclasses.replace(RunConfig(), stages=("contacts", "kinematics"))
    result = refine.run(wrong, config)
    out = result.final
    assert "not this camera's coordinates" in out.solver["image"]["off"]
    assert "image keypoints not used" in caplog.text
    assert "Image keypoints</th><td>not used: the joints project" in report_html(metrics_document(result), result)
    no_camera = {**raw.extras, **{k: seen[k] for k in keys[:2]}}  # the same keypoints (the contacts use them)
    plain = refine.run(motion_from_raw(dataclasses.replace(raw, extras=no_camera)), config).final
    np.testing.assert_array_equal(out.motion.joints, plain.motion.joints)


def test_a_camera_frame_input_keeps_its_bearings_and_its_depth_is_left_loose():
    """Without keypoints, a camera-frame input is held across its camera's rays (its own bearings), not along them:
    on a provided noisy walk in camera coordinates (depth drift along the rays) the fit comes closer to the truth."""
    motion = refine.load(shared_path("forceplate_noisy", "rajagopal_walk__cam.npz"))
    truth = load_truth(shared_path("forceplate", "rajagopal_walk.npz"))
    contacts = refine.detect_contacts(motion)
    fits = {b: refine.fit_kinematics(motion, contacts, KinematicsConfig(bearings=b)) for b in (False, True)}
    assert "image" not in fits[False].report and fits[True].report["image"]["bearings"]
    assert fits[True].report["image"]["bearing_error_mrad"] < 20.0  # the joints stay near their bearings
    metrics = {b: compute_metrics(f.motion, f.floor, f.contacts, body_and_com(f.motion.joints, f.motion.joint_names,
                                                                             70.0, "male")[1], 70.0, None, truth)
               for b, f in fits.items()}
    assert metrics[True]["w_mpjpe_mm"] < 0.85 * metrics[False]["w_mpjpe_mm"]  # measured: 60.6 -> 44.8 mm
    for key in ("penetration_pct", "skate_pct", "float_pct"):
        assert metrics[True][key] <= 2.0


def test_along_its_rays_a_camera_frame_input_follows_its_planted_feet_not_its_drifting_depth():
    """The sample walk in camera coordinates without keypoints, its depth drifting 20 cm (std) along the rays: held
    by its bearings across them and by its heights, its path along them is the planted feet's, and the drift goes
    (measured: input 191 mm, 95 with the absolute term at its world-frame weight, 50 without it)."""
    clean = refine.load(SAMPLES / "walk_truth.npz")
    truth = load_truth(SAMPLES / "walk_truth.npz")
    raw = to_raw(add_monocular_noise(clean, "cam", 1, NoiseConfig(drift_sigma_m=0.2)))
    motion = motion_from_raw(dataclasses.replace(raw, extras={}))
    contacts = refine.detect_contacts(motion)
    error = {}
    for weight in (KinematicsConfig().absolute_weight_bearings, KinematicsConfig().absolute_weight):
        fit = refine.fit_kinematics(motion, contacts, KinematicsConfig(absolute_weight_bearings=weight))
        assert fit.report["image"]["bearings"] and fit.report["input_precision"] == "estimated"
        com = body_and_com(fit.motion.joints, fit.motion.joint_names, 70.0, "male")[1]
        error[weight] = compute_metrics(fit.motion, fit.floor, fit.contacts, com, 70.0, None, truth)["w_mpjpe_mm"]
    assert error[KinematicsConfig().absolute_weight_bearings] < 0.7 * error[KinematicsConfig().absolute_weight]


def test_bearings_are_taken_from_camera_frame_input_only():
    clean = refine.load(SAMPLES / "walk_truth.npz")
    frames = {f: motion_from_raw(to_raw(add_monocular_noise(clean, f, 4))) for f in ("world", "cam", "rootrel")}
    weights = np.ones(clean.joints.shape[:2])
    assert bearings_of(frames["world"], weights) is None and bearings_of(frames["rootrel"], weights) is None
    bearings = bearings_of(frames["cam"], weights)
    assert bearings is not None and bearings.camera.error_px(frames["cam"].joints, bearings.uv, bearings.weight) < 1e-9
