"""Metrics on constructed cases with known answers, and against ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLES
from synthetic import synthetic_squat, synthetic_walk

from refine.body import body_and_com
from refine.contacts import ContactSchedule
from refine.contacts.labels import split_heel_toe
from refine.floor import (
    PRIOR_MAX_TILT_DEG,
    Floor,
    estimate_floor,
    fit_floor,
    fit_plane,
    statics_up,
    tilt_from_up_deg,
)
from refine.metrics import FEET_MASK, compute_metrics, load_truth
from refine.metrics.accuracy import (
    align,
    bone_errors,
    f1,
    horizontal_force_rmse,
    joint_errors,
    sequence_rotation,
)
from refine.metrics.forces import force_metrics, implied_force
from refine.metrics.plausibility import foot_metrics
from refine.motion import Motion
from refine.skeletons import CANONICAL_JOINTS, CONTACT_POINTS

FPS = 100.0


def standing_feet(T: int = 100) -> np.ndarray:
    pts = np.zeros((T, 4, 3))
    pts[:, :, 0] = [0.0, 0.2, 0.0, 0.2]
    pts[:, :, 1] = [0.1, 0.1, -0.1, -0.1]
    return pts


def test_penetration_float_skate_count_what_they_define():
    pts = standing_feet()
    floor = Floor.horizontal()
    contact = np.ones((100, 2), bool)
    pts[:10, 0, 2] = -0.03  # left heel 3 cm deep for 10 frames
    pts[50:60, 2:, 2] = 0.05  # right foot floats 5 cm for 10 frames
    pts[20:40, 2:, 0] += np.arange(20)[:, None] * 0.5 / FPS  # right foot slides at 0.5 m/s
    m = foot_metrics(pts, FPS, floor, contact)
    assert m["penetration_pct"] == pytest.approx(100 * 10 / 400)
    assert m["penetration_max_mm"] == pytest.approx(30.0)
    assert m["float_pct"] == pytest.approx(100 * 10 / 200)
    assert 100 * 18 / 200 <= m["skate_pct"] <= 100 * 21 / 200  # central differences blur the ends
    assert np.isnan(foot_metrics(pts, FPS, floor, np.zeros((100, 2), bool))["float_pct"])


def test_implied_force_is_body_weight_at_rest_and_zero_in_free_fall():
    t = np.arange(100) / FPS
    rest = np.tile([0.0, 0.0, 1.0], (100, 1))
    F = implied_force(rest, FPS, 70.0)
    assert np.allclose(F, [0, 0, 70 * 9.81])
    fall = np.stack([t, 0 * t, 2.0 - 0.5 * 9.81 * t**2], axis=1)
    out = force_metrics(fall, FPS, 70.0, np.ones(100, bool))
    assert out["ballistic_pct_bw"] == pytest.approx(0.0, abs=1e-6)
    out = force_metrics(rest, FPS, 70.0, np.zeros(100, bool))
    assert out["implied_grf_mean_pct_bw"] == pytest.approx(100.0)


def test_reported_force_checks():
    rest = np.tile([0.0, 0.0, 1.0], (50, 1))
    forces = np.zeros((50, 4, 3))
    forces[..., 2] = 70 * 9.81 / 4
    contacts = np.ones((50, 4), bool)
    good = force_metrics(rest, FPS, 70.0, np.zeros(50, bool), forces, contacts)
    assert good["residual_max_pct_bw"] == pytest.approx(0.0, abs=1e-9)
    assert good["friction_violation_pct"] == 0.0
    forces[:10, 0, 0] = 0.8 * forces[:10, 0, 2]  # beyond mu = 0.7
    bad = force_metrics(rest, FPS, 70.0, np.zeros(50, bool), forces, contacts)
    assert bad["friction_violation_pct"] == pytest.approx(100 * 10 / 200)
    assert bad["residual_max_pct_bw"] > 0


def test_alignment_recovers_rigid_and_similarity_maps():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    y = 1.3 * x @ R.T + [1, 2, 3]
    assert np.allclose(align(x, y, scale=True), y)
    assert not np.allclose(align(x, y), y)
    assert np.allclose(align(x, x @ R.T + 5), x @ R.T + 5)


def test_joint_errors_zero_on_truth_and_mm_on_offset():
    d = np.load(SAMPLES / "walk_truth.npz")
    j = d["joints"].astype(float)
    mask = np.ones(19, bool)
    feet = np.array([n.endswith(("heel", "toe")) for n in CANONICAL_JOINTS])
    assert joint_errors(j, j, mask, feet)["w_mpjpe_mm"] == pytest.approx(0, abs=1e-6)
    noisy = j.copy()
    noisy[:, 0, 0] += 0.019  # 19 mm on one joint of 19: the alignment shifts all by 1 mm
    e = joint_errors(noisy, j, mask, feet)
    assert e["w_mpjpe_mm"] == pytest.approx((18 + 18 * 1) / 19, abs=0.05)


def test_floor_normal_error_is_measured_after_the_rigid_alignment():
    """A walk turned 3 degrees about x (and shifted) stands on a floor whose normal turned with it: that normal is
    0 degrees from the truth's up once the alignment turns it back, and the untilted +Z is 3 degrees off."""
    j = np.load(SAMPLES / "walk_truth.npz")["joints"].astype(float)
    mask, feet = np.ones(19, bool), FEET_MASK
    a = np.radians(3.0)
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    tilted = j @ R.T + [0.3, -1.0, 0.05]
    turned = joint_errors(tilted, j, mask, feet, R @ [0.0, 0.0, 1.0])
    assert turned["w_mpjpe_mm"] == pytest.approx(0, abs=1e-6)
    assert turned["floor_normal_error_deg"] == pytest.approx(0, abs=1e-6)
    level = joint_errors(tilted, j, mask, feet, np.array([0.0, 0.0, 2.0]))  # any length: the normal is normalised
    assert level["floor_normal_error_deg"] == pytest.approx(3.0)
    assert "floor_normal_error_deg" not in joint_errors(tilted, j, mask, feet)


def test_bone_errors_separate_one_scale_from_wrong_proportions():
    j = np.load(SAMPLES / "walk_truth.npz")["joints"].astype(float)
    assert bone_errors(j, j, CANONICAL_JOINTS)["bone_error_pct"] == pytest.approx(0, abs=1e-9)
    bigger = bone_errors(1.1 * j, j, CANONICAL_JOINTS)  # a 10 % larger person: every bone, but no proportion
    assert bigger["bone_error_pct"] == pytest.approx(10, abs=1e-6)
    assert bigger["bone_scale"] == pytest.approx(1.1) and bigger["bone_error_sim_max_pct"] == pytest.approx(0, abs=1e-6)
    long_shanks = j.copy()
    for side in "lr":  # both shanks 10 % longer, each foot moved along
        knee, ankle = CANONICAL_JOINTS.index(f"{side}_knee"), CANONICAL_JOINTS.index(f"{side}_ankle")
        below = [CANONICAL_JOINTS.index(f"{side}_{n}") for n in ("ankle", "heel", "toe")]
        long_shanks[:, below] += 0.1 * (j[:, [ankle]] - j[:, [knee]])
    e = bone_errors(long_shanks, j, CANONICAL_JOINTS)
    assert e["bone_scale"] == pytest.approx(1.0)  # the median bone is right
    assert e["bone_errors_sim_pct"]["knee-ankle"] == pytest.approx(10, abs=1e-6)
    assert e["bone_error_sim_max_pct"] == pytest.approx(10, abs=1e-6)
    assert {k for k, v in e["bone_errors_sim_pct"].items() if abs(v) > 1e-6} == {"knee-ankle"}


def test_f1():
    a = np.array([1, 1, 0, 0, 1], bool)
    assert f1(a, a) == 1.0
    assert f1(a, ~a) == 0.0
    assert f1(np.array([1, 0], bool), np.array([1, 1], bool)) == pytest.approx(2 / 3)


def test_floor_fit_recovers_tilt_and_offset():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-2, 2, size=(400, 2))
    n_true = np.array([np.sin(np.radians(2)), 0, np.cos(np.radians(2))])
    z = 0.05 - (n_true[0] * xy[:, 0]) / n_true[2] + rng.normal(0, 0.003, 400)
    z[:20] += 0.3  # outliers: a foot in swing
    n, p = fit_plane(np.column_stack([xy, z]))
    assert np.degrees(np.arccos(n @ n_true)) < 0.3
    assert abs((np.array([0, 0, 0.05]) - p) @ n) < 0.005


def test_across_a_walk_the_floor_takes_its_tilt_from_the_prior():
    """Contacts along a 4 m walk, 0.2 m wide, on a floor tilted 2 degrees across it: the feet cannot show that
    tilt (the fit stays level across), a prior up can; a prior steeper than PRIOR_MAX_TILT_DEG is clipped."""
    rng = np.random.default_rng(2)
    xy = np.column_stack([rng.uniform(-2, 2, 400), rng.choice([-0.1, 0.1], 400)])
    a = np.radians(2.0)
    up = np.array([0.0, -np.sin(a), np.cos(a)])  # tilted about the walking direction x
    z = 0.02 - (up[1] * xy[:, 1]) / up[2] + rng.normal(0, 0.003, 400)
    points = np.column_stack([xy, z])
    angle = lambda n: np.degrees(np.arccos(np.clip(n @ up, -1, 1)))  # noqa: E731
    assert angle(fit_plane(points)[0]) > 1.9
    assert angle(fit_plane(points, prior_up=up)[0]) < 0.2
    assert angle(fit_floor(points, prior_up=up)[0]) < 0.2
    steep = np.array([0.0, -np.sin(np.radians(10)), np.cos(np.radians(10))])
    assert tilt_from_up_deg(fit_plane(points, prior_up=steep)[0]) == pytest.approx(PRIOR_MAX_TILT_DEG, abs=0.05)
    spread = np.column_stack([rng.uniform(-2, 2, (400, 2)), np.full(400, 0.02)])  # the feet span both axes:
    assert tilt_from_up_deg(fit_plane(spread, prior_up=up)[0]) < 0.05  # their own level floor, no prior


def test_statics_put_gravity_across_a_walk_under_the_com():
    """A walk turned 2.5 degrees about its direction: the COM averaged over it stands above the midpoint of the
    feet along the turned up, so statics_up finds the tilt across the walk (along it, heel-to-toe roll biases it)."""
    clean, feet = synthetic_walk(60.0, seconds=5.0)
    a = np.radians(2.5)
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    walk = clean.with_joints(clean.joints @ R.T)
    labels = split_heel_toe(walk, feet)
    up = statics_up(body_and_com(walk.joints, walk.joint_names, 70.0)[1], walk.select(CONTACT_POINTS), labels,
                    walk.fps)
    true_up = R @ [0.0, 0.0, 1.0]
    across = lambda n: np.degrees(np.arctan2(n[1], n[2]))  # noqa: E731
    assert across(up) == pytest.approx(across(true_up), abs=0.1)
    both = labels | labels[:, [2, 3, 0, 1]]  # no steps (both feet down whenever one is) and flights: level
    both[::20] = False
    assert statics_up(body_and_com(walk.joints, walk.joint_names, 70.0)[1], walk.select(CONTACT_POINTS), both,
                      walk.fps) @ [0, 0, 1] == 1.0


def test_statics_put_gravity_over_the_feet_where_the_body_stands_quietly():
    """Squats, the COM over the middle of the feet throughout, turned 2.5 degrees about one floor axis and 1.5 about
    the other: their slow frames (COM under 0.1 m/s, at the top and bottom of each squat) put gravity along the
    turned up, both ways, and the floor under the feet, which span neither axis, takes that tilt from it."""
    squat = synthetic_squat()
    a, b = np.radians(2.5), np.radians(1.5)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    R = Ry @ Rx
    turned = squat.with_joints(squat.joints @ R.T)
    feet = turned.select(CONTACT_POINTS)
    down = np.ones(feet.shape[:2], bool)
    com = body_and_com(turned.joints, turned.joint_names, 70.0)[1]
    up = statics_up(com, feet, down, turned.fps)
    true_up = R @ [0.0, 0.0, 1.0]
    assert np.degrees(np.arccos(np.clip(up @ true_up, -1, 1))) < 0.1
    normal, _ = fit_plane(feet.reshape(-1, 3), prior_up=up)
    assert tilt_from_up_deg(fit_plane(feet.reshape(-1, 3))[0]) < 1e-6  # the feet alone: level
    assert np.degrees(np.arccos(np.clip(normal @ true_up, -1, 1))) < 0.1
    fast = statics_up(com, feet, down, turned.fps, quiet_speed_mps=0.01)  # no quiet frames, no steps: level
    assert fast @ [0, 0, 1] == 1.0


def _tilted(points: np.ndarray, deg: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.radians(deg)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    return points @ R.T, R @ [0.0, 0.0, 1.0]


def test_contacts_on_a_box_and_the_floor_give_the_floor_and_one_raised_level():
    """A drop jump's contacts: a 30 cm box top (more of them) and the floor in front of it, 2 degrees tilted. One
    plane through both would tilt more than 8 degrees; the fit finds the floor's tilt and the box as a level."""
    rng = np.random.default_rng(0)
    box = np.column_stack([rng.uniform(0, 0.4, 300), rng.uniform(-0.2, 0.2, 300), 0.30 + rng.normal(0, 0.005, 300)])
    ground = np.column_stack([rng.uniform(0.8, 1.4, 200), rng.uniform(-0.2, 0.2, 200), rng.normal(0, 0.005, 200)])
    points, up = _tilted(np.concatenate([box, ground]), 2.0)
    assert np.degrees(np.arccos(fit_plane(points)[0] @ up)) > 8.0
    normal, point, levels = fit_floor(points)
    assert np.degrees(np.arccos(normal @ up)) < 0.3
    assert levels == (pytest.approx(0.30, abs=0.005),)
    floor = Floor(normal, point, levels=levels)
    assert np.abs(floor.height(points[300:])).max() < 0.03  # the floor is under the ground contacts
    np.testing.assert_allclose(floor.support(floor.height(points)), np.repeat([levels[0], 0.0], [300, 200]))
    # a support is the highest level a point is on or just below; a point between levels is over the floor
    np.testing.assert_allclose(floor.support(np.array([-0.01, 0.15, 0.27, 0.6])), [0.0, 0.0, levels[0], levels[0]])


def test_a_single_tilted_floor_has_no_levels():
    rng = np.random.default_rng(2)
    walk = np.column_stack([rng.uniform(0, 3, 400), rng.uniform(-0.2, 0.2, 400), rng.normal(0, 0.005, 400)])
    points, up = _tilted(walk, 3.0)
    normal, _, levels = fit_floor(points)
    assert levels == () and np.degrees(np.arccos(normal @ up)) < 0.3


def test_float_is_measured_above_the_support_and_penetration_below_the_floor():
    pts = standing_feet()
    pts[:50, :, 2] = 0.30  # on a 30 cm box for 50 frames, then on the floor
    contact = np.ones((100, 2), bool)
    boxed = foot_metrics(pts, FPS, Floor(np.array([0.0, 0.0, 1.0]), np.zeros(3), levels=(0.30,)), contact)
    assert boxed["float_pct"] == 0.0 and boxed["penetration_pct"] == 0.0
    assert foot_metrics(pts, FPS, Floor.horizontal(), contact)["float_pct"] == pytest.approx(50.0)


def test_horizontal_force_is_compared_in_the_truths_axes():
    """A walk turned 30 degrees about the vertical and tilted 3 degrees, whose COM implies the truth's own
    horizontal forces, agrees with them to rounding once the rigid alignment turns its axes back (its vertical
    load, along its own up, leaks nothing); a truth pushed 0.1 body weights forward is 10 % off."""
    d = np.load(SAMPLES / "walk_truth.npz")
    j, fps = d["joints"].astype(float), float(d["fps"])
    _, com = body_and_com(j, CANONICAL_JOINTS, 70.0)
    truth_force = implied_force(com, fps, 70.0) / (70.0 * 9.81)
    a, b = np.radians(30.0), np.radians(3.0)
    R = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]]) @ np.array(
        [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    moved, up = j @ R.T + [1.0, -2.0, 0.1], R @ [0.0, 0.0, 1.0]
    ours = implied_force(com @ R.T, fps, 70.0, up) / (70.0 * 9.81)
    rotation = sequence_rotation(moved, j, np.ones(19, bool))
    assert rotation == pytest.approx(R.T, abs=1e-9)
    assert horizontal_force_rmse(ours, up, rotation, truth_force[:, :2], 1.0) == pytest.approx(0.0, abs=1e-6)
    pushed = truth_force[:, :2] + [0.1, 0.0]
    assert horizontal_force_rmse(ours, up, rotation, pushed, 1.0) == pytest.approx(10.0, abs=1e-6)
    assert horizontal_force_rmse(ours, [0.0, 0.0, 1.0], np.eye(3), truth_force[:, :2], 1.0) > 5  # unturned: off


def test_clean_walk_truth_is_plausible_against_its_measured_contacts():
    """On clean mocap with force-plate contacts the figures must be near their ideal values."""
    truth = load_truth(SAMPLES / "walk_truth.npz")
    m = Motion(truth.joints, CANONICAL_JOINTS, truth.fps)
    contacts = ContactSchedule.from_feet(truth.contact, "force plates")
    floor = estimate_floor(m, contacts.labels)
    assert floor.tilt_deg() < 1.0
    pelvis_com = m["pelvis"]  # crude COM stand-in for the test: the pelvis
    out = compute_metrics(m, floor, contacts, pelvis_com, truth.mass, truth=truth)
    assert out["penetration_pct"] < 1.0
    assert out["w_mpjpe_mm"] == pytest.approx(0.0, abs=1e-6)
    assert out["contact_f1_left"] == 1.0
    assert out["float_pct"] < 5.0
