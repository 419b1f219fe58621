"""Contact detection: exact decoding with minimum durations, the shipped model, invariances, errors."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from conftest import SAMPLES, shared_path
from synthetic import synthetic_jump, synthetic_walk

import refine
from refine.contacts.ballistic import BallisticPrior
from refine.contacts.decode import min_run_ok, viterbi
from refine.contacts.features import contact_features
from refine.contacts.ground_line import GroundLinePrior, ground_line_heights
from refine.contacts.labels import split_heel_toe
from refine.contacts.model import ContactModel
from refine.contacts.stage import ContactsConfig, detect_contacts
from refine.contacts.train import TrainConfig, fit, floor_contact_ceiling, noisy_batches, resample
from refine.errors import InputError
from refine.metrics.accuracy import f1
from refine.metrics.truth import Truth
from refine.motion import Motion


def _score(y, u, p_on, p_off):
    d = np.diff(y.astype(int))
    return float((y * u).sum() - p_on * (d == 1).sum() - p_off * (d == -1).sum())


@pytest.mark.parametrize("d_c,d_f", [(1, 1), (2, 3), (4, 2)])
def test_viterbi_is_exact_and_respects_minimum_durations(d_c, d_f):
    rng = np.random.default_rng(d_c * 10 + d_f)
    u = rng.normal(0, 2, size=(1, 11))
    feasible = [np.array(y) for y in itertools.product([0, 1], repeat=11) if min_run_ok(np.array(y), d_c, d_f)]
    best = max(_score(y, u[0], 0.3, 0.6) for y in feasible)
    got = viterbi(u, 0.3, 0.6, d_c, d_f)[0]
    assert min_run_ok(got, d_c, d_f)
    assert _score(got, u[0], 0.3, 0.6) == pytest.approx(best)
    many = viterbi(rng.normal(size=(16, 400)), 0.0, 0.0, d_c, d_f)
    assert all(min_run_ok(row, d_c, d_f) for row in many)


def test_shipped_model_loads_and_is_small():
    model = ContactModel.load()
    assert set(model.weights) == {f"{point}/{kind}{image}" for point in ("heel", "toe")
                                  for kind in ("global", "rootrel") for image in ("", "+image")}
    assert all(v["p_on"] >= 0 and v["p_off"] >= 0 for v in model.weights.values())
    from refine.resources import model_file

    assert len(model_file("contacts_v1.json").read_bytes()) < 300_000


@pytest.mark.parametrize("fps", [30.0, 60.0, 100.0])
def test_synthetic_walk_contacts_are_recovered(fps):
    motion, truth = synthetic_walk(fps)
    sched = detect_contacts(motion)
    assert sched.labels.shape == (motion.n_frames, 4)
    for k in range(2):
        assert f1(sched.feet[:, k], truth[:, k]) > 0.9
    assert set(sched.phases()) == {"l_heel", "l_toe", "r_heel", "r_toe"}


def test_labels_do_not_change_with_rotation_translation_or_scale():
    motion = refine.load(SAMPLES / "walk_noisy_world.npz")
    base = detect_contacts(motion).labels
    c, s = np.cos(1.1), np.sin(1.1)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    for joints in (motion.joints @ R.T, motion.joints + [3.0, -2.0, 0.4], 1.1 * motion.joints):
        other = detect_contacts(motion.with_joints(joints)).labels
        assert np.mean(other == base) > 0.98


def test_no_feet_is_a_clear_error():
    motion = refine.load(SAMPLES / "walk_noisy_world.npz")
    upper = [i for i, n in enumerate(motion.joint_names) if not n.endswith(("heel", "toe"))]
    bare = Motion(motion.joints[:, upper], tuple(motion.joint_names[i] for i in upper), motion.fps)
    with pytest.raises(InputError, match="foot points"):
        detect_contacts(bare)
    with pytest.raises(InputError, match="ankle"):
        refine.io.motion_from_raw(refine.io.RawPose(motion.joints[:, :5], list(motion.joint_names[:5]), 60.0))


def test_heuristic_is_available_and_labelled():
    motion = refine.load(SAMPLES / "walk_noisy_world.npz")
    sched = detect_contacts(motion, ContactsConfig(method="heuristic"))
    assert sched.source.startswith("rule")
    with pytest.raises(InputError):
        ContactsConfig(method="magic")


def test_training_is_deterministic_on_a_small_set():
    from refine.contacts.labels import split_heel_toe
    from refine.contacts.train import Clip

    truth = np.load(SAMPLES / "walk_truth.npz")
    motion = refine.load(SAMPLES / "walk_truth.npz")
    clip = Clip("walk", motion, split_heel_toe(motion, truth["contact"]))
    config = TrainConfig(seeds=(1,), frames=("world", "rootrel"), epochs=2, resample_fps=())
    a = fit(noisy_batches([clip], config), config)
    b = fit(noisy_batches([clip], config), config)
    assert a.to_json() == b.to_json()
    assert resample(clip, 30.0).motion.n_frames == 76


@pytest.mark.xfail(strict=True, reason="issue 3 acceptance not met yet: held-out mean F1 on the real MediaPipe "
                   "clips is 0.72 (heuristic 0.29), and labels of contact with the floor reach 0.84 at best (the "
                   "parkour truth counts a foot on the vault box); see models/contacts_v1.md")
def test_mean_f1_on_real_mediapipe_clips():
    shared_path("mediapipe33")
    from refine.contacts.train import evaluate_mediapipe

    result = evaluate_mediapipe(ContactModel.load(), shared_path())
    assert result["mean_f1"] >= 0.85


def test_the_floor_contact_ceiling_scores_labels_blind_to_a_foot_on_a_box():
    """The left foot stands on the floor, the right one on a 1 m box: labels that find every floor contact and
    nothing else score 1 on the left and 0 on the right; with the right foot on the floor too, 1."""
    from refine.skeletons import CANONICAL_JOINTS

    T, names = 20, list(CANONICAL_JOINTS)
    joints = np.zeros((T, len(names), 3))
    contact = np.zeros((T, 2), bool)
    contact[:10, 0] = contact[5:15, 1] = True
    for j in ("r_ankle", "r_toe"):
        joints[5:15, names.index(j), 2] = 1.0
    truth = Truth(joints, 25.0, contact=contact, contact_valid=np.ones((T, 2), bool))
    assert floor_contact_ceiling(truth) == pytest.approx(0.5)
    joints[..., 2] += 2.0  # the same scene with its floor 2 m up
    assert floor_contact_ceiling(truth) == pytest.approx(0.5)
    joints[..., 2] = 0.05
    assert floor_contact_ceiling(truth) == pytest.approx(1.0)


def test_features_are_finite_and_fps_free():
    motion, _ = synthetic_walk(100.0)
    X = contact_features(motion)
    assert np.isfinite(X).all() and X.shape[:2] == (motion.n_frames, 4)


@pytest.mark.parametrize("trial", ["hamner_subject02_running", "rajagopal_walk", "opencap_s4_DJ1"])
def test_clean_mocap_rule_agrees_with_force_plates(trial):
    """The rule that labels the clean-mocap training clips, checked on clean joints against force plates:
    overlap, and the timing of touch-downs and lift-offs (a fixed 1 m/s speed limit put the running ones late)."""
    from refine.contacts.labels import rule_feet
    from refine.contacts.train import onset_errors
    from refine.metrics import load_truth

    path = shared_path("forceplate", f"{trial}.npz")
    truth = load_truth(path)
    feet = rule_feet(refine.load(path))
    valid = truth.contact_valid
    scores = [f1(feet[valid[:, k], k], truth.contact[valid[:, k], k].astype(bool)) for k in range(2)]
    assert min(scores) >= 0.9
    errors = np.array(onset_errors(feet, truth.contact.astype(bool), valid))
    assert np.mean(errors <= 1) >= 0.8  # the fixed 1 m/s limit: 62 % on the running trial


def _filmed(motion, camera_x: float = 12.0, height: float = 1.0, focal: float = 1000.0):
    """The motion with the image keypoints of a static pinhole camera at (camera_x, 0, height) looking along -x
    (towards the walker, who comes closer), rows growing downwards."""
    p = motion.joints - np.array([camera_x, 0.0, height])
    forward, right, down = np.array([-1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, -1.0])
    uv = focal * np.stack([p @ right, p @ down], axis=-1) / (p @ forward)[..., None] + np.array([640.0, 360.0])
    return dataclasses.replace(motion, extras={**motion.extras, "image_joints": uv})


def test_feet_far_above_the_image_floor_row_are_not_on_the_floor():
    """A walk towards a static camera (depth 12 -> 7 m: the floor's row moves 0.7 leg lengths down the image,
    which a constant row would read as the feet rising) keeps its planted feet within 0.25 leg lengths of the
    floor row (0.15 measured: the row is the nearest foot's, the other stands up to 0.6 m further back), so the
    floor-row rule leaves the model's labels alone; the same body lifted 1 m for its last second (hanging from a
    bar: the pose alone looks like standing) stands 1.1 leg lengths above the row there, and the rule turns those
    labels off."""
    walk, feet = synthetic_walk(60.0, seconds=4.0)
    filmed = _filmed(walk)
    truth = split_heel_toe(walk, feet)
    h = ground_line_heights(filmed)
    assert np.abs(h[truth]).max() < 0.25
    model = ContactModel.load()
    assert np.array_equal(model.predict(filmed).labels, model.predict(filmed, GroundLinePrior(None)).labels)
    lifted = walk.joints.copy()
    lifted[-60:] = lifted[-61] + np.array([0.0, 0.0, 1.0])  # the last pose, held still 1 m up
    hanging = _filmed(walk.with_joints(lifted))
    assert ground_line_heights(hanging)[-50:].min() > 1.0
    labels = model.predict(hanging).labels
    assert not labels[-50:].any() and labels[:-70].any()
    off = detect_contacts(hanging, ContactsConfig(ground_line_max=float("inf")))  # a config file's way to turn it off
    np.testing.assert_array_equal(off.labels, model.predict(hanging, GroundLinePrior(None)).labels)
    assert off.labels[-50:].any() and "floor-row" not in off.source


def _root_relative(motion):
    return motion.with_joints(motion.joints - motion["pelvis"][:, None], root_relative=True)


@pytest.mark.parametrize("fps", [30.0, 60.0, 100.0])
def test_a_jumps_flight_is_found_from_the_pose_alone(fps):
    """Root-relative, a jump's flight looks like standing still (the feet keep their place under the pelvis), and
    the model labels all of it contact; the COM over the feet decelerating at twice g at take-off and landing, with
    a parabola between them that matches the take-off speed, finds it within 3 frames, and the labels there turn
    to flight. The take-off at the hips' 2.5 m/s (the body model's COM: 2.0 m/s, flight 0.41 s). At 25 fps only a
    higher jump is found (the hips at 3 m/s)."""
    jump, flight = synthetic_jump(fps=fps, v0=2.5)
    rel = _root_relative(jump)
    frames = np.flatnonzero(flight)
    found = BallisticPrior().jumps(rel, np.ones((rel.n_frames, 4), bool))
    assert len(found) == 1
    assert abs(found[0].first - frames[0]) <= 3 and abs(found[0].last - frames[-1]) <= 3
    assert found[0].v0 == pytest.approx(9.81 / 2 * frames.size / rel.fps, rel=0.1)  # flight time = 2 v0 / g
    on = detect_contacts(rel).labels.any(axis=1)
    off = detect_contacts(rel, ContactsConfig(jump_flights=False)).labels.any(axis=1)
    assert off[flight].all()  # the model alone: stance throughout
    assert on[flight].sum() <= 4 and on[~flight].all()
    for end in range(frames[-1] - 3, frames[-1] + 5):  # a clip that ends in the flight or at the landing
        cut = Motion(rel.joints[:end], rel.joint_names, fps, root_relative=True)
        assert all(j.last < end for j in BallisticPrior().jumps(cut, np.ones((end, 4), bool)))


@pytest.mark.parametrize("root_relative", [False, True])
def test_walking_has_no_jump(root_relative):
    walk, _ = synthetic_walk(100.0)
    walk = _root_relative(walk) if root_relative else walk
    assert BallisticPrior().jumps(walk, np.ones((walk.n_frames, 4), bool)) == []


def test_the_jump_rule_finds_the_drop_jumps_flight_in_root_relative_noisy_input():
    """The force-plate drop jump without its path (forceplate_noisy, root-relative): the 0.4 s flight after the
    rebound is found where the plates read it, and the foot-level F1 against the plates rises (0.77 -> 0.93 with
    the shipped model)."""
    motion = refine.load(shared_path("forceplate_noisy", "opencap_s4_DJ1__rootrel.npz"))
    truth = refine.load_truth(shared_path("forceplate", "opencap_s4_DJ1.npz"))
    air = ~truth.contact.any(axis=1) & truth.contact_valid.all(axis=1)
    edges = np.flatnonzero(np.diff(air[140:].astype(int))) + 141  # after the step off the box: rebound's flight
    takeoff, landing = edges[1], edges[2] - 1
    model = ContactModel.load()
    found = BallisticPrior().jumps(motion, model.predict(motion, ballistic=BallisticPrior(enabled=False)).labels)
    assert len(found) == 1 and abs(found[0].first - takeoff) <= 3 and abs(found[0].last - landing) <= 3

    def foot_f1(labels):
        feet = np.stack([labels[:, :2].any(1), labels[:, 2:].any(1)], axis=1)
        v = truth.contact_valid
        return np.mean([f1(feet[v[:, k], k], truth.contact[v[:, k], k]) for k in range(2)])

    with_rule = foot_f1(model.predict(motion).labels)
    assert with_rule > foot_f1(model.predict(motion, ballistic=BallisticPrior(enabled=False)).labels) + 0.1
    assert with_rule > 0.9
