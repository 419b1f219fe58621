"""Kinematic fit: planted feet, the floor, constant bones, the global path of root-relative input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import SAMPLES, shared_path
from synthetic import synthetic_walk

import refine
from refine.body import body_and_com
from refine.contacts import ContactSchedule
from refine.contacts.labels import split_heel_toe
from refine.gaps import nan_runs
from refine.kinematics import KinematicsConfig, fit_kinematics, solve
from refine.kinematics.camera import Camera, Keypoints
from refine.kinematics.fit import _onto_input_path, lifted_stance_edges
from refine.kinematics.skeleton import CHAIN, IDX, Skeleton
from refine.kinematics.solve import (
    N_Q,
    Terms,
    _bandwidth,
    _evaluate,
    _isotropic_gram,
    _Linearization,
    _Weights,
    frames_reached,
)
from refine.metrics.accuracy import joint_errors
from refine.metrics.forces import implied_force
from refine.signal import lowpass
from refine.skeletons import CONTACT_POINTS

FEET = np.array([n.endswith(("heel", "toe")) for n in IDX])


def _noisy(motion, sigma=0.01, seed=0):
    rng = np.random.default_rng(seed)
    return motion.with_joints(motion.joints + rng.normal(0, sigma, motion.joints.shape))


def _schedule(motion, feet):
    return ContactSchedule(split_heel_toe(motion, feet), None, "truth")


def test_planted_points_stay_within_5_mm_and_bones_are_constant():
    clean, feet = synthetic_walk(60.0)
    fit = fit_kinematics(_noisy(clean), _schedule(clean, feet))
    x = fit.motion.joints
    for p, name in enumerate(("l_heel", "l_toe", "r_heel", "r_toe")):
        for a, b in nan_runs(fit.contacts.labels[:, p]):
            pts = x[a:b, IDX[name], :2]
            assert np.linalg.norm(pts - pts.mean(axis=0), axis=1).max() < 0.005
    for parent, child in CHAIN:
        L = np.linalg.norm(x[:, IDX[child]] - x[:, IDX[parent]], axis=1)
        assert np.ptp(L) < 1e-9
        assert L[0] == pytest.approx(fit.skeleton.bone_length(parent, child))
    assert fit.report["status"] == "converged"
    assert (fit.floor.height(x[:, FEET]) > -0.002).all()  # nothing below the floor


def test_bone_lengths_of_a_noisy_input_are_those_of_the_clean_one():
    clean, _ = synthetic_walk(60.0)
    truth = Skeleton.from_joints(clean.joints)
    y = _noisy(clean, sigma=0.015).joints  # 15 mm per axis, as monocular estimates
    noisy = Skeleton.from_joints(y)
    plain = np.median(np.linalg.norm(y[:, IDX["l_heel"]] - y[:, IDX["l_ankle"]], axis=1))
    assert plain > 1.05 * truth.bone_length("l_ankle", "l_heel")  # what a plain median gives
    for parent, child in CHAIN:
        assert noisy.bone_length(parent, child) == pytest.approx(truth.bone_length(parent, child), rel=0.03)
    assert noisy.hip_width == pytest.approx(truth.hip_width, rel=0.03)


def test_height_term_keeps_the_vertical_motion_the_forces_come_from():
    """Without it the vertical path is left to the acceleration prior over all joints and comes out flattened:
    on this noisy walk (10 mm) the pelvis height error is 28 mm without, 16 mm with, and the vertical force the
    body model's COM implies (both low-passed at 6 Hz) 49 % against 35 % body weight RMSE."""
    clean, feet = synthetic_walk(60.0)
    noisy, contacts = _noisy(clean), _schedule(clean, feet)

    def vertical_force(m):
        return implied_force(lowpass(body_and_com(m.joints, m.joint_names, 70.0)[1], 60.0, 6.0), 60.0, 70.0)[5:-5, 2]

    truth = vertical_force(clean)
    errors = {}
    for weight in (0.0, 1.0):
        fit = fit_kinematics(noisy, contacts, KinematicsConfig(height_weight=weight))
        errors[weight] = (np.sqrt(np.mean((fit.motion["pelvis"][:, 2] - clean["pelvis"][:, 2]) ** 2)),
                          np.sqrt(np.mean((vertical_force(fit.motion) - truth) ** 2)))
    assert errors[1.0][0] < 0.75 * errors[0.0][0]
    assert errors[1.0][1] < 0.85 * errors[0.0][1]


def test_clean_mocap_goes_in_nearly_unchanged():
    truth = np.load(SAMPLES / "walk_truth.npz")
    clean = refine.load(SAMPLES / "walk_truth.npz")
    fit = fit_kinematics(clean, _schedule(clean, truth["contact"]))
    err = joint_errors(fit.motion.joints, clean.joints, np.ones(19, bool), FEET)
    assert err["w_mpjpe_mm"] < 20.0


def test_a_precise_input_keeps_its_own_path():
    """The planted feet carry an estimate's path; a precise input's path is its own: its pelvis stays within
    1 cm of the input's (5 mm here), where at an estimate's absolute weight it drifts 2.5 cm along the walk."""
    truth = np.load(SAMPLES / "walk_truth.npz")
    clean = refine.load(SAMPLES / "walk_truth.npz")
    drift = []
    for weight in (KinematicsConfig().absolute_weight_precise, KinematicsConfig().absolute_weight):
        config = dataclasses.replace(KinematicsConfig(), absolute_weight_precise=weight)
        fit = fit_kinematics(clean, _schedule(clean, truth["contact"]), config)
        assert fit.report["input_precision"] == "precise"
        drift.append(np.abs(fit.motion["pelvis"] - clean["pelvis"]).max())
    assert drift[0] < 0.01 and drift[1] > 0.02


def test_a_stopped_solve_goes_on_exactly_from_its_point_and_damping():
    """The first pass stops after a few iterations to measure the input's precision; an estimate's pass then goes
    on from there with the damping it stopped at, which must give the uninterrupted solve's result exactly. A
    precise input's pass stops there (KinematicsConfig.precision_probe_iterations)."""
    walk, feet = synthetic_walk(60.0, seconds=2.0)
    y = _noisy(walk, 0.02).joints
    skel = Skeleton.from_joints(y)
    labels = split_heel_toe(walk, feet)

    def terms(iterations: int) -> Terms:
        return Terms(y, np.ones(y.shape[:2]), False, 60.0, labels, config=KinematicsConfig(max_iterations=iterations))

    q0 = skel.initial_params(y)
    whole, rep = solve.levenberg_marquardt(skel, q0, terms(30))
    part, stop = solve.levenberg_marquardt(skel, q0, terms(3))
    assert stop["status"] == "max_iterations" and rep["iterations"] > 3
    rest, more = solve.levenberg_marquardt(skel, part, terms(30), stop["mu"])
    np.testing.assert_array_equal(rest, whole)
    assert stop["iterations"] + more["iterations"] == rep["iterations"]
    clean = refine.load(SAMPLES / "walk_truth.npz")
    fit = fit_kinematics(clean, _schedule(clean, np.load(SAMPLES / "walk_truth.npz")["contact"]))
    assert fit.report["passes"][0]["iterations"] <= KinematicsConfig().precision_probe_iterations


def test_the_input_path_moves_each_pose_by_its_mean_offset_over_the_joints_the_input_has():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(5, 19, 3))
    shift = rng.normal(size=(5, 1, 3))
    y = x + shift + rng.normal(0, 1e-3, x.shape)
    y[2, 4] = np.nan  # a joint the input lacks in one frame
    y[3] = np.nan  # and a frame without any: left where it is
    moved = _onto_input_path(np.zeros((5, 7)), x, y, np.ones((5, 19)))
    np.testing.assert_allclose(moved[[0, 1, 2, 4], :3], shift[[0, 1, 2, 4], 0], atol=1e-3)
    np.testing.assert_array_equal(moved[3], 0.0)
    np.testing.assert_array_equal(moved[:, 3:], 0.0)


def test_a_label_above_the_floor_is_dropped_at_the_inputs_own_precision():
    """Contact labels on a swinging toe 7-9.5 cm up: a precise input disowns them (its fit's residual is
    1 cm on this procedural walk, whose bones vary, so labels are held to 6 cm) and the toe keeps its height
    there; a 3 cm noisy input keeps the 10 cm tolerance, within which such a height is noise. (The walk's feet are
    left free to bend: held rigid against its varying leg bones, its residual is 1.3 cm.)"""
    clean, feet = synthetic_walk(60.0)
    labels = split_heel_toe(clean, feet)
    toe = clean["l_toe"][:, 2] - clean["l_toe"][:, 2].min()
    swing = np.flatnonzero(~feet[:, 0] & (toe > 0.07) & (toe < 0.095))
    run = swing[: np.argmax(np.diff(swing) > 1) + 1]  # the first rising stretch of one swing
    assert len(run) >= 3
    labels[run, 1] = True
    fit = fit_kinematics(clean, ContactSchedule(labels, None, "test"), KinematicsConfig(rigid_foot_spread_m=0.0))
    assert fit.report["fit_noise_m"] < 0.012
    assert fit.report["contact_drop_above_m"] < 0.07
    assert not fit.contacts.labels[run, 1].any()
    height = fit.floor.height(fit.motion["l_toe"][run])
    assert np.abs(height - toe[run]).max() < 0.015
    noisy = fit_kinematics(_noisy(clean, 0.03), ContactSchedule(labels, None, "test"))
    assert noisy.report["fit_noise_m"] > 0.02
    assert noisy.report["contact_drop_above_m"] == pytest.approx(0.10)


def test_a_root_relative_inputs_labels_its_guessed_first_heights_disowned_come_back_on_the_floor():
    """The sample root-relative drop jump ends landing, both toes labelled down. Its first pass, whose heights are
    the start path's guess, held them 10 cm up in some frames, the last one among them (12 labels dropped there);
    the next pass, held by the labels kept, has those points on the floor, so they come back and the last pass pins
    them: the dynamics then carries the landing to the clip's end (measured: 1.9 body weights in its last frame,
    where without the labels the force had to fall to 0; 16 IPOPT iterations, 30 before)."""
    motion = refine.load(SAMPLES / "dropjump_noisy_rootrel.npz")
    contacts = refine.detect_contacts(motion)
    assert contacts.labels[-1, [1, 3]].all()
    fit = fit_kinematics(motion, contacts)
    assert fit.report["contacts_dropped"] == 0
    assert fit.contacts.labels[-1, [1, 3]].all()
    toes = fit.motion.select(CONTACT_POINTS)[-1, [1, 3]]
    assert np.abs(fit.floor.clearance(toes)).max() < 0.005
    dynamics = refine.fit_dynamics(fit, mass=60.2)
    assert dynamics.forces[-1, :, 2].sum() > 60.2 * 9.81


def test_labels_lingering_at_the_ends_of_a_mocap_stance_are_trimmed_and_the_feet_follow_the_input():
    """The classifier holds bmclab_walk1's heels through the start of heel-off and lays its toes down a
    frame or two early, 1.5-3 cm above their level in those stances, which the 3 cm floor rule keeps:
    pinned there, the fit pulls those points 2 cm below the input. Trimmed, they follow it."""
    motion = refine.load(shared_path("forceplate", "bmclab_walk1.npz"))
    contacts = refine.detect_contacts(motion)
    fit = fit_kinematics(motion, contacts)
    pinned = fit_kinematics(motion, contacts, dataclasses.replace(KinematicsConfig(), edge_lift_min_m=np.inf))
    trimmed = pinned.contacts.labels & ~fit.contacts.labels
    assert trimmed.sum() >= 20 and not (fit.contacts.labels & ~pinned.contacts.labels).any()
    names = ("l_heel", "l_toe", "r_heel", "r_toe")
    given = fit.floor.height(motion.select(names))
    gap = [np.abs(f.floor.height(f.motion.select(names)) - given)[trimmed].mean() for f in (fit, pinned)]
    assert gap[0] < 0.008 and gap[1] > 0.015  # 5.6 and 19 mm


def test_only_the_ends_of_a_stance_that_rise_are_trimmed():
    labels = np.zeros((50, 4), bool)
    labels[10:40, 0] = True
    heights = np.zeros((50, 4))
    heights[10:12, 0] = 0.02  # touch-down still above the stance's level
    heights[25, 0] = 0.03  # a blip inside the stance
    heights[35:40, 0] = np.linspace(0.0, 0.04, 5)  # heel-off
    lifted = lifted_stance_edges(labels, heights, 0.015)
    np.testing.assert_array_equal(np.flatnonzero(lifted[:, 0]), [10, 11, 37, 38, 39])
    assert not lifted[:, 1:].any()
    heights[10:40, 0] = 0.05  # a stance wholly above its own level cannot be: nothing trimmed
    assert not lifted_stance_edges(labels, heights, 0.015).any()


def test_steps_into_and_out_of_a_flight_are_free_when_asked():
    """A stance edge step weighs landing_weight while another point stands through it, flight_landing_weight (0) when
    none does (the take-off into a flight and the landing from it) with free_flights, and landing_weight without."""
    T = 12
    contacts = np.zeros((T, 4), bool)
    contacts[0:5, 0] = True  # left heel; the right heel stands through its lift-off at step 4 -> 5
    contacts[3:8, 2] = True  # right heel, then a flight over frames 8-9
    contacts[10:, 1] = True  # left toe lands from the flight at step 9 -> 10
    y, w = np.zeros((T, len(IDX), 3)), np.ones((T, len(IDX)))
    config = KinematicsConfig()
    full = 60.0 / config.planted_speed_mps

    def planted(free_flights):
        return _Weights.of(Terms(y, w, True, 60.0, contacts, config=config, free_flights=free_flights)).planted

    free, held = planted(True), planted(False)
    assert free[4, 0] == held[4, 0] == pytest.approx(config.landing_weight * full)  # the other foot stands
    assert free[7, 2] == free[9, 1] == 0.0  # into and out of the flight
    assert held[7, 2] == held[9, 1] == pytest.approx(config.landing_weight * full)
    np.testing.assert_array_equal(free[contacts[1:] & contacts[:-1]], full)  # within a stance: as before


def test_tilted_floor_is_recovered():
    clean, feet = synthetic_walk(60.0, seconds=5.0)
    tilt = np.radians(3.0)
    R = np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]])
    tilted = clean.with_joints(clean.joints @ R.T + [0, 0, 0.05])
    fit = fit_kinematics(_noisy(tilted, 0.005), _schedule(tilted, feet))
    true_normal = R @ np.array([0.0, 0.0, 1.0])
    assert np.degrees(np.arccos(fit.floor.normal @ true_normal)) < 0.5


def test_an_estimates_floor_tilted_across_its_walk_is_recovered_from_statics():
    """A walk turned 2.5 degrees about its direction, with an estimate's noise (2 cm): the feet, 0.2 m apart,
    cannot show the tilt across the walk; the body's statics (its COM above the feet on average) can."""
    clean, feet = synthetic_walk(60.0, seconds=5.0)
    a = np.radians(2.5)
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    tilted = clean.with_joints(clean.joints @ R.T)
    fit = fit_kinematics(_noisy(tilted, 0.02), _schedule(tilted, feet))
    assert fit.report["input_precision"] == "estimated"
    assert np.degrees(np.arccos(fit.floor.normal @ (R @ [0.0, 0.0, 1.0]))) < 0.5


def test_root_relative_input_gets_its_path_back():
    clean, feet = synthetic_walk(60.0)
    rel = clean.with_joints(clean.joints - clean["pelvis"][:, None], root_relative=True)
    fit = fit_kinematics(_noisy(rel), _schedule(clean, feet))
    assert not fit.motion.root_relative
    err = joint_errors(fit.motion.joints, clean.joints, np.ones(19, bool), FEET)
    assert err["w_mpjpe_sim_mm"] < 50.0
    travelled = np.linalg.norm(fit.motion["pelvis"][-1, :2] - fit.motion["pelvis"][0, :2])
    assert travelled == pytest.approx(np.linalg.norm(clean["pelvis"][-1, :2] - clean["pelvis"][0, :2]), rel=0.1)


def test_root_relative_squat_lowers_the_pelvis_and_keeps_its_planted_feet():
    """A root-relative squat: the feet rise towards the fixed pelvis. The start path lowers the pelvis
    instead (planted points at height 0), so no planted label is dropped as "above the floor" and the
    body's height follows the truth's (before, the bottom 27 % of the squat lost every foot contact)."""
    path = shared_path("forceplate", "opencap_s4_squats1.npz")
    clean = refine.load(path)
    truth = refine.load_truth(path)
    part = slice(0, int(4.0 * clean.fps))  # the first squats: 4 s
    clean = clean.with_joints(clean.joints[part], confidence=clean.confidence[part])
    rel = clean.with_joints(clean.joints - clean["pelvis"][:, None], root_relative=True)
    feet = truth.contact[part] & truth.contact_valid[part]
    assert feet.all(), "this stretch stands on both plates throughout"
    fit = fit_kinematics(rel, _schedule(clean, feet))
    assert fit.report["contacts_dropped"] == 0
    assert fit.contacts.feet.all()
    depth_truth = clean["pelvis"][:, 2] - np.median(clean["pelvis"][:, 2])
    depth_fit = fit.motion["pelvis"] @ fit.floor.normal
    depth_fit = depth_fit - np.median(depth_fit)
    assert np.ptp(depth_truth) > 0.2, "the stretch holds a real squat"
    assert np.max(np.abs(depth_fit - depth_truth)) < 0.03


def test_noisy_sample_improves_on_every_foot_figure(tmp_path):
    config = refine.RunConfig(stages=("contacts", "kinematics"))
    truth = refine.load_truth(SAMPLES / "walk_truth.npz")
    result = refine.run(refine.load(SAMPLES / "walk_noisy_world.npz"), config, truth)
    before, after = result.metrics["contacts"], result.metrics["kinematics"]
    assert after["penetration_pct"] <= 1.0 < before["penetration_pct"]
    assert after["float_pct"] <= 2.0 and after["skate_pct"] < 0.1 * before["skate_pct"]
    assert after["w_mpjpe_mm"] < before["w_mpjpe_mm"] and after["pa_mpjpe_mm"] < before["pa_mpjpe_mm"]
    assert after["implied_grf_max_pct_bw"] < 0.2 * before["implied_grf_max_pct_bw"]


def _camera_keypoints(y: np.ndarray, rng: np.random.Generator, depth: str) -> Keypoints:
    """A camera 4 m away looking at the points y (T, J, 3) horizontally, their images with 4 px of noise, random
    weights; projected at each point's own depth or (``depth`` 'held') at depths 10 cm off."""
    rotation = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])  # looks along +x, +Z up
    camera = Camera(rotation, -rotation @ (y.mean(axis=(0, 1)) - [4.0, 0.0, 0.0]), np.array([1000.0, 1100, 640, 360]))
    uv = camera.project(y)[0] + rng.normal(0, 4.0, y.shape[:2] + (2,))
    held = camera.coordinates(y)[..., 2] + 0.1 if depth == "held" else None
    return Keypoints(camera, uv, rng.uniform(0.2, 1.0, y.shape[:2]), held)


@pytest.mark.parametrize(("frames", "root_relative", "floor", "chunk", "cutoff_hz", "image", "noise"),
                         [(8, False, True, 3, 6.0, None, 0.02), (6, True, True, 32, 6.0, "own", 0.02),
                          (7, False, False, 2, 6.0, "held", 0.02), (8, False, True, 3, np.inf, None, 0.02),
                          (12, False, True, 5, 6.0, None, 0.0)])
def test_lm_step_solves_the_damped_normal_equations_of_the_residuals(frames, root_relative, floor, chunk, cutoff_hz,
                                                                     image, noise, monkeypatch):
    """The step built blockwise (tangent-radial split, J'J without J, banded Cholesky, assembled ``chunk`` frames
    at a time, in the band the terms reach: three frames with the smooth term, two without it) is the step of the
    dense LM system (J'J + mu diag(J'J) + 1e-9) dq = -J'r, with J by central differences of every residual (the
    gauge and the image term's too; a noise-free input's rigid feet: the foot term's)."""
    monkeypatch.setattr(solve, "CHUNK", chunk)
    rng = np.random.default_rng(frames)
    walk, feet = synthetic_walk(60.0, seconds=1.0)
    y = (_noisy(walk, noise) if noise else walk).joints[20: 20 + frames]
    skel = Skeleton.from_joints(y)
    normal = np.array([0.05, -0.02, 1.0]) / np.linalg.norm([0.05, -0.02, 1.0])
    contacts = split_heel_toe(walk, feet)[20: 20 + frames]
    terms = Terms(y, rng.uniform(0.2, 1.0, y.shape[:2]), root_relative, 60.0, contacts,
                  normal if floor else None, np.array([0.0, 0.0, 0.03]) if floor else None,
                  KinematicsConfig(smooth_cutoff_hz=cutoff_hz),
                  image=_camera_keypoints(y, rng, image) if image else None)
    q = skel.initial_params(_noisy(walk, 0.03, seed=1).joints[20: 20 + frames])
    q[:, 3:] *= rng.uniform(0.9, 1.1, q[:, 3:].shape)  # directions off unit length: the gauge is live
    lever, wt = skel.lever(), _Weights.of(terms)
    assert wt.foot.all() == (noise == 0.0)  # the foot term is on exactly where the input's feet are rigid

    def residuals(flat):
        return np.concatenate([v.ravel() for v in _evaluate(lever, flat.reshape(q.shape), terms, wt)[1]])

    h = 1e-6
    jac = np.stack([(residuals(q.ravel() + h * e) - residuals(q.ravel() - h * e)) / (2 * h)
                    for e in np.eye(q.size)], axis=1)
    x, r, _ = _evaluate(lever, q, terms, wt)
    reach = frames_reached(wt)
    assert reach == (3 if np.isfinite(cutoff_hz) else 2)
    band = np.empty((frames * N_Q, _bandwidth(lever, reach) + 1))
    system = _Linearization(lever, _isotropic_gram(lever, wt, reach), q, x, r, terms, wt, band, np.empty_like(band))
    jtj = jac.T @ jac
    for mu in (1e-3, 1.0):
        dense = -np.linalg.solve(jtj + mu * np.diag(np.diag(jtj)) + 1e-9 * np.eye(q.size), jac.T @ residuals(q.ravel()))
        assert np.abs(system.step(mu).ravel() - dense).max() < 1e-6 * np.abs(dense).max()


def test_a_rigid_input_foot_stays_rigid():
    """The skeleton's heel and toe hang from the ankle at a free angle; where the input's foot is rigid (its heel-toe
    distance constant, as a BVH's or a body model's), the fit keeps it so (this walk's feet stretched by 61-85 mm
    under the planted, floor and smooth terms without it), and a marker-like foot that varies stays free."""
    walk, feet = synthetic_walk(60.0, seconds=3.0)
    contacts = ContactSchedule(split_heel_toe(walk, feet), np.zeros((walk.n_frames, 4)), "truth")
    heel, toe = [IDX[f"{s}_heel"] for s in "lr"], [IDX[f"{s}_toe"] for s in "lr"]

    def spread(x):  # peak-to-peak heel-toe distance per foot, m
        return np.ptp(np.linalg.norm(x[:, heel] - x[:, toe], axis=2), axis=0)

    assert spread(walk.joints).max() < 1e-9
    assert spread(fit_kinematics(walk, contacts).motion.joints).max() < 0.003
    assert spread(fit_kinematics(walk, contacts, KinematicsConfig(rigid_foot_spread_m=0.0)).motion.joints).min() > 0.03
    wobbly = walk.joints.copy()
    wobbly[:, toe] += 0.01 * np.sin(np.arange(walk.n_frames) / 5.0)[:, None, None] * [1.0, 0.0, 0.0]
    assert not _Weights.of(Terms(wobbly, np.ones(wobbly.shape[:2]), False, 60.0, contacts.labels)).foot.any()


def test_a_step_turns_no_bone_more_than_the_limit_and_small_steps_pass_unchanged():
    rng = np.random.default_rng(0)
    dq = rng.normal(scale=0.01, size=(5, 3 + 3 * solve.N_DIRS))
    dq[2, 3 + 3 * 4: 6 + 3 * 4] = [0.0, 0.9, 0.0]  # frame 2 would turn one bone by ~0.9 rad
    limited = solve._limit_turn(dq, 0.3)
    turn = np.linalg.norm(limited[:, 3:].reshape(5, -1, 3), axis=2).max(axis=1)
    assert turn[2] == pytest.approx(0.3)
    np.testing.assert_allclose(limited[2], dq[2] * 0.3 / 0.9)  # the frame's whole step, shortened along itself
    np.testing.assert_array_equal(np.delete(limited, 2, axis=0), np.delete(dq, 2, axis=0))


def test_windowed_fit_is_one_seamless_motion_close_to_the_whole_sequence_fit():
    clean, feet = synthetic_walk(60.0, seconds=12.0)
    noisy, contacts = _noisy(clean), _schedule(clean, feet)
    # the whole-sequence problem solved to convergence: the default tolerance stops early, and where it stops is
    # luck (on this input 1 mm of W-MPJPE either side of the minimum)
    whole = fit_kinematics(noisy, contacts, KinematicsConfig(tolerance=1e-6, max_iterations=200))
    config = KinematicsConfig(window_s=4.0, overlap_s=1.0)
    windowed = fit_kinematics(noisy, contacts, config)
    assert [p["windows"] for p in windowed.report["passes"]] == [4, 4, 4]
    x, y = windowed.motion.joints, whole.motion.joints
    for p, name in enumerate(("l_heel", "l_toe", "r_heel", "r_toe")):  # planted across the seams too
        for a, b in nan_runs(windowed.contacts.labels[:, p]):
            pts = x[a:b, IDX[name], :2]
            assert np.linalg.norm(pts - pts.mean(axis=0), axis=1).max() < 0.005
    # no jolt at a seam: the largest joint acceleration is that of the whole-sequence fit
    accel = lambda m: np.linalg.norm(np.diff(m, 2, axis=0), axis=-1).max()  # noqa: E731
    assert accel(x) < 1.2 * accel(y)
    truth_err = [joint_errors(m, clean.joints, np.ones(19, bool), FEET)["w_mpjpe_mm"] for m in (x, y)]
    assert truth_err[0] < 1.1 * truth_err[1]
    pelvis_relative = np.linalg.norm((x - x[:, [IDX["pelvis"]]]) - (y - y[:, [IDX["pelvis"]]]), axis=-1)
    assert pelvis_relative.mean() < 0.003


def test_without_terms_that_couple_frames_the_step_is_solved_one_frame_wide_and_equals_the_full_band():
    """The full-body recovery's IK has no smooth or planted term: J'J is block diagonal, and the LM builds and
    factorizes a band one frame wide; the step must be the full three-frame band's."""
    motion, feet = synthetic_walk(fps=100.0)
    x = motion.joints
    skel = Skeleton.from_joints(x)
    config = KinematicsConfig(sigma_data_m=0.01, absolute_weight=1.0, smooth_cutoff_hz=np.inf,
                              planted_speed_mps=np.inf)
    labels = np.repeat(feet, 2, axis=1)
    terms = Terms(x + 0.01, np.ones(x.shape[:2]), False, motion.fps, labels, np.array([0.0, 0.0, 1.0]),
                  np.zeros(3), config)
    lever, wt = skel.lever(), _Weights.of(terms)
    assert frames_reached(wt) == 1 and frames_reached(_Weights.of(dataclasses.replace(
        terms, config=dataclasses.replace(config, planted_speed_mps=0.02)))) == 2
    q = skel.initial_params(x)
    xx, r, _ = _evaluate(lever, q, terms, wt)
    steps = []
    for frames in (1, 3):
        band = np.empty((len(x) * N_Q, _bandwidth(lever, frames) + 1))
        gram = _isotropic_gram(lever, wt, frames)
        steps.append(_Linearization(lever, gram, q, xx, r, terms, wt, band, np.empty_like(band)).step(1e-3))
        assert band.shape[1] == (N_Q if frames == 1 else _bandwidth(lever) + 1)
    np.testing.assert_allclose(steps[0], steps[1], atol=1e-12)
