"""The dynamics stage: exact physics on synthetic motions, timing repair, validity on a real sample."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import SAMPLES, shared_path
from scipy.optimize import nnls
from synthetic import synthetic_walk

import refine
from refine.body import body_and_com
from refine.contacts.schedule import ContactSchedule
from refine.dynamics import DynamicsConfig, fit_dynamics
from refine.dynamics.problem import Problem
from refine.dynamics.recovery import _carry_feet, com_goal, pull
from refine.dynamics.reference import Reference
from refine.dynamics.support import unsupported_flights
from refine.dynamics.timing import refine_timing
from refine.dynamics.variables import edges
from refine.dynamics.windows import solve_windows
from refine.errors import StageError
from refine.floor import Floor
from refine.kinematics import KinematicFit
from refine.kinematics.skeleton import IDX, Skeleton
from refine.metrics.forces import GRAVITY_MPS2
from refine.signal import com_acceleration
from refine.skeletons import CANONICAL_JOINTS as CANONICAL
from refine.windowing import window_starts

FPS = 100.0
MASS = 70.0
G = 9.81


def _pose() -> tuple[refine.Motion, np.ndarray]:
    """The synthetic walk and its first double-support pose (19, 3)."""
    motion, feet = synthetic_walk(fps=FPS)
    t = int(np.flatnonzero(feet.all(axis=1))[0])
    return motion, motion.joints[t]


def _reference(path: np.ndarray, contacts: np.ndarray, ground: float = 0.0) -> Reference:
    """The double-support pose carried rigidly along ``path`` (T, 3); the floor touches its lowest
    foot point when the path is at height ``ground``."""
    motion, pose = _pose()
    joints = pose[None] + path[:, None]
    m = motion.with_joints(joints, confidence=np.ones(joints.shape[:2]))
    feet = [m.index(n) for n in ("l_heel", "l_toe", "r_heel", "r_toe")]
    floor = Floor.horizontal(float(pose[feet, 2].min()) + ground)
    return Reference.from_motion(m, ContactSchedule(contacts), floor, MASS)


def test_the_friction_pyramid_is_the_largest_square_inside_the_cone():
    """Its edges lie on the cone, so no mix of them leans more than mu, and a load leaning 0.65 along the floor
    (beyond the 0.49 of edges at mu / sqrt 2) is one of its forces; 0.75 is not."""
    E = edges(0.7)
    np.testing.assert_allclose(np.linalg.norm(E[:2], axis=0) / E[2], 0.7)
    f = np.random.default_rng(0).random((2000, 4)) @ E.T
    assert np.all(np.linalg.norm(f[:, :2], axis=1) <= 0.7 * f[:, 2] + 1e-12)
    for lean, reachable in ((0.65, True), (0.75, False)):
        for direction in ([1.0, 0.0], [0.0, -1.0]):
            assert (nnls(E, [*(lean * np.array(direction)), 1.0])[1] < 1e-9) == reachable


def test_ballistic_flight_has_zero_force_and_the_exact_parabola():
    t = np.arange(60) / FPS
    path = np.stack([1.2 * t, 0.1 * t, 0.3 + 2.0 * t - 0.5 * G * t**2], axis=1)
    ref = _reference(path, np.zeros((60, 4), bool))
    sol = Problem(ref, DynamicsConfig()).solve(ref.contacts)
    assert sol.success
    assert np.abs(sol.forces).max() == 0.0
    np.testing.assert_allclose(sol.com, ref.com, atol=1e-5)  # the kinematic COM is the parabola
    acc = com_acceleration(sol.com, FPS)
    np.testing.assert_allclose(acc, np.tile([0.0, 0.0, -G], (60, 1)), atol=1e-3)


def test_standing_still_carries_body_weight_with_the_centre_of_pressure_under_the_com():
    ref = _reference(np.zeros((50, 3)), np.ones((50, 4), bool))
    sol = Problem(ref, DynamicsConfig()).solve(ref.contacts)
    assert sol.success
    total = sol.forces.sum(axis=1)
    np.testing.assert_allclose(total, np.tile([0.0, 0.0, MASS * G], (50, 1)), atol=1e-3 * MASS * G)
    left, right = sol.forces[:, :2, 2].sum(axis=1), sol.forces[:, 2:, 2].sum(axis=1)
    assert np.all(left > 0.2 * MASS * G) and np.all(right > 0.2 * MASS * G)  # both feet carry load
    cop = (sol.forces[..., 2:3] * sol.points).sum(axis=1) / total[:, 2:3]
    np.testing.assert_allclose(cop[:, :2], sol.com[:, :2], atol=0.01)


def test_quiet_stance_holds_the_load_split_still_under_a_wiggling_com():
    """Standing on both feet for 2 s with the COM wiggling 5 mm sideways at 1.5 Hz (an estimate's noise): quiet
    stance, in which the prior holds the total force along the floor and the load split stiller; without it the
    wiggle's sideways force moves load between the feet over twice as much (std 0.007 against 0.025 at the
    default 0.1 BW, with an estimate's COM tracking scale, which fit_dynamics uses where this prior applies).
    A stance shorter than 0.5 s, or one that carries twice body weight, is not quiet."""
    T = 200
    t = np.arange(T) / FPS
    path = np.zeros((T, 3))
    path[:, 1] = 0.005 * np.sin(2 * np.pi * 1.5 * t)
    standing = np.ones((T, 4), bool)
    ref = _reference(path, standing)
    assert ref.quiet(standing, 0.5, 0.25).all()
    assert not ref.quiet(standing, 2.5, 0.25).any()
    lifted = _reference(np.stack([0 * t, 0 * t, 0.5 * G * t**2], axis=1), standing)  # 2 body weights
    assert not lifted.quiet(standing, 0.5, 0.25).any()
    mid = slice(20, -20)
    share, along = {}, {}
    estimate = DynamicsConfig(com_sigma_m=DynamicsConfig().com_sigma_estimated_m)
    for key, config in (("quiet", estimate), ("off", DynamicsConfig(com_sigma_m=estimate.com_sigma_m,
                                                                      quiet_stance_s=math.inf))):
        sol = Problem(ref, config).solve(standing)
        assert sol.success
        left = sol.forces[:, :2, 2].sum(axis=1) / sol.forces[..., 2].sum(axis=1)
        share[key] = float(np.std(left[mid]))
        along[key] = float(np.abs(sol.forces[mid].sum(axis=1)[:, :2]).max())
    assert share["quiet"] < 0.5 * share["off"]
    assert along["quiet"] < 0.5 * along["off"]


def _on_the_left_foot(over: np.ndarray, standing: list[int], T: int = 200) -> Reference:
    """The double-support pose with the right foot lifted 15 cm and the body moved over the left foot until its
    COM is above ``over`` + the left toe point along the floor, held still on the points ``standing``
    (heel-toe 20 cm along x: the toe's pad reaches 6 cm ahead, the sole 3 cm either side)."""
    motion, pose = _pose()
    pose = pose.copy()
    at = {n: motion.index(n) for n in ("r_ankle", "r_heel", "r_toe", "l_ankle", "l_heel", "l_toe")}
    pose[[at["r_ankle"], at["r_heel"], at["r_toe"]], 2] += 0.15
    body = [j for j in range(len(pose)) if j not in (at["l_ankle"], at["l_heel"], at["l_toe"])]
    for _ in range(4):  # the moved joints carry most of the mass: the COM converges in a few steps
        com = body_and_com(pose[None], motion.joint_names, MASS)[1][0]
        pose[body, :2] += pose[at["l_toe"], :2] + over - com[:2]
    contacts = np.zeros((T, 4), bool)
    contacts[:, standing] = True
    m = motion.with_joints(np.repeat(pose[None], T, axis=0), confidence=np.ones((T, len(pose))))
    return Reference.from_motion(m, ContactSchedule(contacts), Floor.horizontal(float(pose[at["l_toe"], 2])), MASS)


def _on_one_forefoot(T: int = 200) -> Reference:
    """Still on the left toe alone, the COM 3 cm ahead of it."""
    return _on_the_left_foot(np.array([0.03, 0.0]), [1], T)


def test_a_toe_holds_the_body_still_on_its_pad_ahead_of_the_toe_point():
    ref = _on_one_forefoot()
    np.testing.assert_allclose(ref.com[0, :2] - ref.points[0, 1, :2], [0.03, 0.0], atol=1e-4)
    mid = slice(50, 150)  # away from the ends, whose conditions are free
    sol = Problem(ref, DynamicsConfig()).solve(ref.contacts)
    assert sol.success
    np.testing.assert_allclose(sol.forces[mid, 1], np.tile([0.0, 0.0, MASS * G], (100, 1)), atol=0.01 * MASS * G)
    np.testing.assert_allclose(sol.force_points[mid, 1, :2], sol.com[mid, :2], atol=3e-3)  # under the COM
    np.testing.assert_allclose(sol.com[mid], ref.com[mid], atol=3e-3)  # and the body stays where it is
    np.testing.assert_array_equal(sol.force_points[:, [0, 2, 3]], sol.points[:, [0, 2, 3]])
    # at the toe point itself, nothing under the COM can hold it still: the body moves instead
    at_toe = Problem(ref, DynamicsConfig(toe_pad=0.0)).solve(ref.contacts)
    assert at_toe.success and np.abs(at_toe.com[mid] - ref.com[mid]).max() > 0.01


def test_a_foot_holds_the_body_still_with_its_sole_beside_the_heel_toe_line():
    """The COM 2 cm beside the left foot's heel-toe line, midway along it: the load's centre of pressure moves
    across the sole, under the COM, and the body stays; on the line alone (no sole) it cannot, and moves (how far
    depends on the COM tracking scale: 9 mm at the default 1 cm, 14 mm at 2 cm, against 0.2 and 1.1 with the
    sole)."""
    ref = _on_the_left_foot(np.array([-0.1, 0.02]), [0, 1])
    mid = slice(50, 150)
    np.testing.assert_allclose(ref.com[0, :2] - ref.points[0, :2, :2].mean(axis=0), [0.0, 0.02], atol=2e-3)
    sol = Problem(ref, DynamicsConfig()).solve(ref.contacts)
    assert sol.success
    load = sol.forces[mid, :2, 2]
    np.testing.assert_allclose(load.sum(axis=1), MASS * G, rtol=0.01)
    cop = (load[..., None] * sol.force_points[mid, :2, :2]).sum(axis=1) / load.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(cop, sol.com[mid, :2], atol=3e-3)
    np.testing.assert_allclose(sol.com[mid], ref.com[mid], atol=3e-3)
    on_line = Problem(ref, DynamicsConfig(sole_half_width=0.0)).solve(ref.contacts)
    moved = np.abs(on_line.com[mid] - ref.com[mid]).max()
    assert on_line.success and moved > 0.005 and moved > 10 * np.abs(sol.com[mid] - ref.com[mid]).max()


def _weight_shift(T: int = 80) -> tuple[Reference, np.ndarray]:
    """The double-support pose with its feet side by side and the COM over their middle, the body (all but the
    feet) moving towards the left foot at 0.1 m/s (from rest over the first 0.2 s) until the sequence ends in
    the middle of the shift; and the left foot's share of the load that its dynamics ask for (from the lateral
    moment balance: CoP_y = c_y + (dL_x/dt - h F_y) / F_z)."""
    motion, pose = _pose()
    pose = pose.copy()
    at = {n: motion.index(n) for n in motion.joint_names}
    for part in ("ankle", "heel", "toe"):
        pose[at["r_" + part], 0] = pose[at["l_" + part], 0]
    feet = [at[f"{side}_{part}"] for side in "lr" for part in ("ankle", "heel", "toe")]
    body = [j for j in range(len(pose)) if j not in feet]
    middle = 0.5 * (pose[at["l_heel"], 0] + pose[at["l_toe"], 0])
    for _ in range(4):
        pose[body, 0] += middle - body_and_com(pose[None], motion.joint_names, MASS)[1][0, 0]
    t = np.arange(T) / FPS
    joints = np.repeat(pose[None], T, axis=0)
    joints[:, body, 1] += np.where(t < 0.2, 0.25 * t**2, 0.1 * (t - 0.1))[:, None]
    m = motion.with_joints(joints, confidence=np.ones(joints.shape[:2]))
    floor = Floor.horizontal(float(pose[[at["l_heel"], at["l_toe"]], 2].min()))
    ref = Reference.from_motion(m, ContactSchedule(np.ones((T, 4), bool)), floor, MASS)
    acc, height = com_acceleration(ref.com, FPS), ref.com[:, 2] - floor.point[2]
    moment = np.gradient(ref.angmom[:, 0], 1 / FPS) - height * MASS * acc[:, 1]
    cop_y = ref.com[:, 1] + moment / (MASS * (G + acc[:, 2]))
    y_left, y_right = pose[at["l_heel"], 1], pose[at["r_heel"], 1]
    return ref, (cop_y - y_right) / (y_left - y_right)


def test_the_load_keeps_moving_between_the_feet_to_the_last_frame():
    """A force-rate prior at full strength would flatten the forces at the ends of the motion (a first-difference
    penalty's natural boundary condition is zero slope): its scale grows near the ends, so a sequence that ends
    in the middle of a weight shift keeps shifting to its last frame."""
    ref, share = _weight_shift()
    errors = []
    for scale in (DynamicsConfig().ends_force_rate_scale, 1.0):
        sol = Problem(ref, DynamicsConfig(ends_force_rate_scale=scale)).solve(ref.contacts)
        assert sol.success
        left = sol.forces[:, :2, 2].sum(axis=1) / sol.forces[:, :, 2].sum(axis=1)
        errors.append(np.abs(left - share)[-10:].mean())
        assert np.abs(left - share)[30:50].mean() < 0.03  # mid-shift either way
    assert errors[0] < 0.035 and errors[1] > 1.5 * errors[0]  # 0.025 and 0.050 of the load


def _hop(late: int = 0, ts: float = 0.2) -> tuple[np.ndarray, np.ndarray, int]:
    """A vertical hop: falling flight, ``ts`` s of stance pushing with 2 body weights (c'' = +g) that
    turns -v0 into +v0 (v0 = g ts / 2), rising flight. Touch-down and take-off fall on frames, which are
    labelled stance (they carry half the push in the central difference). Returns the COM path, contacts
    with the touch-down labelled ``late`` frames late, and the touch-down frame."""
    t0 = 0.15
    v0 = G * ts / 2
    t = np.arange(70) / FPS
    fall, tau, rise = np.minimum(t - t0, 0.0), np.clip(t - t0, 0.0, ts), np.maximum(t - t0 - ts, 0.0)
    z = (-v0 * fall - 0.5 * G * fall**2) + (-v0 * tau + 0.5 * G * tau**2) + (v0 * rise - 0.5 * G * rise**2)
    stance = (t >= t0 - 1e-9) & (t <= t0 + ts + 1e-9)
    touch = int(np.flatnonzero(stance)[0])
    labels = np.repeat(stance[:, None], 4, axis=1)
    labels[touch:touch + late] = False
    return np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1), labels, touch


# Exact, noise-free motion: priors that expect no noise (weak jerk, impacts may load at once).
EXACT = DynamicsConfig(jerk_sigma_mps3=2000.0, smooth_touchdown=False, timing_rounds=3)


def test_the_timing_loop_restores_a_late_touch_down_and_leaves_correct_boundaries_alone():
    path, labels, touch = _hop(late=1)
    truth = _hop(late=0)[1]
    problem = Problem(_reference(path, labels), EXACT)
    fixed, _ = refine_timing(problem, problem.solve(labels), EXACT)
    assert fixed.contacts[touch].all(), "the touch-down frame did not rejoin the stance"
    np.testing.assert_array_equal(fixed.contacts, truth)


def test_the_timing_loop_leaves_a_correct_schedule_alone():
    path, labels, _ = _hop(late=0)
    problem = Problem(_reference(path, labels), EXACT)
    fixed, moves = refine_timing(problem, problem.solve(labels), EXACT)
    assert moves == [] and np.array_equal(fixed.contacts, labels)


def test_a_problem_built_for_one_schedule_leaves_out_its_free_rows_and_finds_the_same_solution():
    path, labels, _ = _hop()  # flights: every stillness row is free there
    ref = _reference(path, labels)
    generic, specific = Problem(ref, DynamicsConfig()), Problem(ref, DynamicsConfig(), schedule=labels)
    a, b = generic.solve(labels), specific.solve(labels)
    assert a.success and b.success
    assert b.lam_g.size < a.lam_g.size
    np.testing.assert_allclose(b.forces, a.forces, atol=1e-4 * ref.weight)
    np.testing.assert_allclose(b.com, a.com, atol=1e-6)
    with pytest.raises(ValueError, match="one contact schedule"):
        specific.solve(~labels)


@pytest.fixture(scope="module")
def sample_result():
    motion = refine.load(SAMPLES / "walk_noisy_world.npz")
    truth = refine.load_truth(SAMPLES / "walk_truth.npz")
    return refine.run(motion, truth=truth)


def test_the_written_motion_obeys_the_dynamics_with_the_written_forces(sample_result):
    res = sample_result
    assert res.failed is None
    final = res.final
    assert final.name == "dynamics"
    m = res.metrics["dynamics"]
    assert m["residual_mean_pct_bw"] <= 1.0
    assert m["friction_violation_pct"] == 0.0 and m["unilateral_violation_pct"] == 0.0
    assert m["swing_force_max_n"] == 0.0
    # planted feet stay planted through the stance edges too (issue 4's bound; 1.08 % before landing targets)
    assert m["skate_pct"] <= 0.5
    # the written COM is the body model's COM of the written joints, within 1 cm
    _, com = body_and_com(final.motion.joints, final.motion.joint_names, res.mass)
    assert np.abs(com - final.com).max() < 0.01
    # and the forces match the plates better than chance: correlation per foot
    assert m["vgrf_left_r"] > 0.8 and m["vgrf_right_r"] > 0.8
    # accuracy is kept: W-MPJPE at most 1.05 x that of the kinematic fit
    assert m["w_mpjpe_mm"] <= 1.05 * res.metrics["kinematics"]["w_mpjpe_mm"]


def test_a_standing_foot_is_carried_whole_onto_its_optimized_points():
    """The recovery's target: a standing heel goes onto its optimized point, and its free toe and its ankle move
    with it, so the foot keeps its shape (a toe left behind would pull the heel off its point in the IK; on the
    sample walk's last frame it had, 4 mm, a skating frame). A foot with both points standing moves by their mean
    move; a swinging foot is not moved."""
    rng = np.random.default_rng(0)
    target = rng.normal(size=(3, len(IDX), 3))
    before = target.copy()
    points = np.full((3, 4, 3), np.nan)
    near = np.zeros((3, 4), bool)
    points[0, 0] = before[0, IDX["l_heel"]] + [0.01, 0.0, -0.002]  # frame 0: left heel standing, toe free
    near[0, 0] = True
    points[1, 2:] = before[1, [IDX["r_heel"], IDX["r_toe"]]] + [[0.0, 0.004, 0.0], [0.0, 0.002, 0.0]]  # both
    near[1, 2:] = True
    _carry_feet(target, points, near)
    np.testing.assert_allclose(target[0, IDX["l_heel"]], points[0, 0])
    for joint in ("l_toe", "l_ankle"):
        np.testing.assert_allclose(target[0, IDX[joint]] - before[0, IDX[joint]], [0.01, 0.0, -0.002])
    np.testing.assert_allclose(target[1, [IDX["r_heel"], IDX["r_toe"]]], points[1, 2:])
    np.testing.assert_allclose(target[1, IDX["r_ankle"]] - before[1, IDX["r_ankle"]], [0.0, 0.003, 0.0])
    untouched = [j for j in range(len(IDX)) if j not in (IDX["l_heel"], IDX["l_toe"], IDX["l_ankle"])]
    np.testing.assert_array_equal(target[0, untouched], before[0, untouched])
    np.testing.assert_array_equal(target[2], before[2])  # no foot standing


def test_the_final_com_keeps_a_precise_body_and_falls_freely_in_flight():
    """The recovery's COM goal c* + g: an estimate goes all the way onto the optimized COM; a precise body keeps
    the share 1 - k of its offset's slow course in stance, never more than gap_max_m; in flight the gap is smoothed
    so the joints' own COM falls as freely as the optimized one, and nowhere does it jump (where the flight's
    smoothing met the stance it once accelerated at 17 m/s^2 here)."""
    config = DynamicsConfig()
    assert pull(0.025, config) > 0.95 and pull(0.003, config) < 0.3  # a monocular estimate, a capture
    T = 200
    t = np.arange(T) / FPS
    flight = (t > 0.8) & (t < 1.2)
    com_opt = np.stack([t, 0 * t, 1.0 + 0.1 * np.sin(t)], axis=1)
    offset = np.zeros((T, 3))
    slow = 0.004 * np.sin(2 * np.pi * 1.5 * t)
    offset[:, 0] = slow + 0.0005 * np.sin(2 * np.pi * 20 * t)  # slow + jitter
    offset[:, 1] = np.where(t > 1.6, 0.05, 0.0)  # a 5 cm disagreement at the end
    k = 0.2
    np.testing.assert_array_equal(com_goal(com_opt + offset, com_opt, FPS, 1.0, flight, config), com_opt)
    gap = com_goal(com_opt + offset, com_opt, FPS, k, flight, config) - com_opt
    stance = ~np.convolve(flight, np.ones(41), "same").astype(bool) & (t < 1.5)  # 0.2 s+ off flight and step
    np.testing.assert_allclose(gap[stance, 0], (1 - k) * slow[stance], atol=3e-4)
    assert np.linalg.norm(gap, axis=1).max() <= config.gap_max_m + 1e-12
    assert np.linalg.norm(gap[t > 1.7], axis=1).min() > 0.9 * config.gap_max_m  # held at the bound
    acc = lambda x: np.abs(np.diff(x, 2, axis=0))[flight[1:-1]].max() * FPS**2  # noqa: E731
    assert acc(gap[:, 0]) < 0.3 * acc((1 - k) * offset[:, 0])  # the jitter's 20 Hz acceleration is gone in flight
    everywhere = np.abs(np.diff(gap, 2, axis=0)).max() * FPS**2
    assert everywhere < 0.5 * config.gap_accel_stance_sigma_mps2  # no jump at the flight's edges


def test_a_precise_capture_keeps_its_joints(tmp_path):
    """Clean mocap in (the sample walk's truth): the dynamics moves the joints little (issue 5: W-MPJPE at most
    1.05 x the kinematic fit's; the body model's COM error is left as a gap under 1 cm instead of moving the
    whole body by it), while the written COM obeys the dynamics with the written forces."""
    truth = refine.load_truth(SAMPLES / "walk_truth.npz")
    res = refine.run(refine.load(SAMPLES / "walk_truth.npz"), truth=truth)
    assert res.failed is None and res.final.solver["input_precision"] == "precise"
    m = res.metrics["dynamics"]
    assert m["w_mpjpe_mm"] <= 1.05 * res.metrics["kinematics"]["w_mpjpe_mm"]
    assert m["residual_mean_pct_bw"] <= 1.0
    assert m["joints_residual_mean_pct_bw"] <= 3.0  # the joints' own COM nearly obeys them too (7.3 once)
    assert 0.0 < m["com_gap_max_mm"] < 10.0
    assert m["skate_pct"] == 0.0


def test_the_final_joints_of_a_drop_jump_imply_the_written_forces():
    """Clean capture of a drop jump (flights, hard landings): the final joints' own COM needs about the forces
    written beside them, and no more peak force than the kinematic joints did. (The recovery once left the gap
    between the two COMs jumping where the flights met the stance: a joints' residual of 794 % of body weight,
    an implied peak of 820 % against the kinematic joints' 295 %.)"""
    res = refine.run(refine.load(SAMPLES / "dropjump_truth.npz"))
    assert res.failed is None
    kin, dyn = res.metrics["kinematics"], res.metrics["dynamics"]
    assert dyn["joints_residual_max_pct_bw"] <= 50.0
    assert dyn["implied_grf_max_pct_bw"] <= 1.1 * kin["implied_grf_max_pct_bw"]
    assert dyn["ballistic_pct_bw"] <= 10.0


def test_windows_stitch_into_one_motion_that_obeys_the_dynamics_and_matches_the_single_nlp(sample_result):
    kin = next(o for o in sample_result.outputs if o.name == "kinematics")
    ref = Reference.from_motion(kin.motion, kin.contacts, kin.floor, sample_result.mass)
    single, _ = solve_windows(ref, DynamicsConfig())
    # windows far shorter than the default 10 s (the sample lasts 2.5 s), with the default 1 s overlap
    stitched, problem = solve_windows(ref, DynamicsConfig(window_s=1.5, overlap_s=1.0))
    starts = window_starts(ref.n_frames, problem.T, round(1.0 * ref.fps))
    assert stitched.success and stitched.report["windows"] == len(starts) > 2
    acc = com_acceleration(stitched.com, ref.fps)
    residual = ref.mass * (acc - ref.gravity) - stitched.forces.sum(axis=1)
    assert np.abs(residual[1:-1]).max() < 1e-3 * ref.weight  # at the seams too
    feet = (slice(0, 2), slice(2, 4))
    foot = [stitched.forces[:, s, 2].sum(axis=1) - single.forces[:, s, 2].sum(axis=1) for s in feet]
    assert np.sqrt(np.mean(np.square(foot))) < 0.03 * ref.weight  # force-plate errors are 10-20 % (issue 5)


def test_a_fast_landing_may_load_at_the_rate_its_speed_asks_for_and_a_slow_one_is_left_alone():
    """A hop landing at 1.8 m/s (0.4 s of stance): through the impact the force-rate and jerk scales grow by
    1.8, so through the landing the optimized COM follows the exact kinematic one more closely than under the
    walking-rate prior, and the force comes closer to the true push.
    A hop landing at 0.8 m/s (as running does) is not an impact."""
    path, labels, touch = _hop(ts=0.4)
    ref = _reference(path, labels)
    ((frame, speed),) = ref.landings(labels)
    assert frame == touch and speed == pytest.approx(G * 0.4 / 2 - G * 1.5 / FPS, rel=1e-6)
    scale = ref.impact_scale(labels, 1.0, 0.1)
    assert (scale[touch - 1: touch + 10] == speed).all()
    assert (scale[: touch - 1] == 1.0).all() and (scale[touch + 10:] == 1.0).all()
    on, off = (Problem(ref, DynamicsConfig(impact_speed_mps=v)).solve(labels) for v in (1.0, math.inf))
    assert on.success and off.success
    landing = slice(touch - 1, touch + 10)
    gap = [np.linalg.norm(sol.com - ref.com, axis=1)[landing].mean() for sol in (on, off)]
    assert gap[0] < 0.8 * gap[1]  # 3.3 and 4.5 mm
    err = [np.abs(sol.forces[landing, :, 2].sum(axis=1) / ref.weight - 2.0).mean() for sol in (on, off)]
    assert err[0] < err[1]  # the push is 2 body weights from the touch-down on
    slow_path, slow_labels, _ = _hop()
    slow = _reference(slow_path, slow_labels)
    assert slow.landings(slow_labels)[0][1] < 1.0
    assert (slow.impact_scale(slow_labels, 1.0, 0.1) == 1.0).all()


def test_impacts_are_relaxed_for_precise_input_only():
    """The kinematic fit says how precise the input is (its residual: 2-4 mm on mocap): precise input lets the
    landing load at once, an estimate (whose touch-down frame is uncertain) keeps the smooth loading."""
    path, labels, _ = _hop(ts=0.4)
    motion, pose = _pose()
    m = motion.with_joints(pose[None] + path[:, None], confidence=np.ones((len(path), len(pose))))
    floor = _reference(path, labels).floor
    for precision, impacts in (("precise", 1), ("estimated", 0)):
        fit = KinematicFit(m, Skeleton.from_joints(m.joints), floor, ContactSchedule(labels),
                           {"input_precision": precision})
        assert len(fit_dynamics(fit, mass=MASS).report["impacts"]) == impacts


def test_a_failed_solve_says_what_to_try_by_why_ipopt_stopped():
    """Out of iterations: more of them. Locally infeasible: the contacts and the floor, which set the bounds, naming
    the raised levels the kinematic fit found (a walk rising 1 m over its 2.4 s came out of the kinematic fit on
    stairs of 3 levels, on which IPOPT reports Infeasible_Problem_Detected)."""
    from refine.dynamics.fit import _failure_hint

    motion, _ = _pose()
    stairs = KinematicFit(motion, None, Floor(np.array([0.0, 0.0, 1.0]), np.zeros(3), levels=(0.25, 0.5)), None, {})
    assert "max_iterations" in _failure_hint("Maximum_Iterations_Exceeded", stairs)
    hint = _failure_hint("Infeasible_Problem_Detected", stairs)
    assert "no motion within its bounds" in hint and "3 levels" in hint and "max_iterations" not in hint


def test_a_flight_held_up_by_something_else_is_refused_and_a_free_fall_is_not():
    t = np.arange(80) / FPS
    flight = np.zeros((80, 4), bool)
    hanging = np.stack([0.5 * t, 0 * t, 0.2 + 0 * t], axis=1)  # 0.8 s at one height, no foot down
    (held,) = unsupported_flights(_reference(hanging, flight))
    assert (held.start, held.stop) == (0, 80) and held.rms_m > 0.2
    falling = np.stack([0.5 * t, 0 * t, 0.2 + 2.0 * t - 0.5 * G * t**2], axis=1)
    assert unsupported_flights(_reference(falling, flight)) == []
    motion, pose = _pose()
    m = motion.with_joints(pose[None] + hanging[:, None], confidence=np.ones((80, len(pose))))
    floor = _reference(hanging, flight).floor
    fit = KinematicFit(m, Skeleton.from_joints(m.joints), floor, ContactSchedule(flight), {})
    with pytest.raises(StageError, match="does not fall like a free body"):
        fit_dynamics(fit, mass=MASS)


def test_a_drop_jump_stands_on_its_box_then_lands_on_the_floor():
    """opencap_s4_DJ1 (clean mocap): the subject stands on a ~30 cm box, drops onto the force plates and jumps.
    The kinematic floor is the plates' floor with the box top as a raised level (one plane through both tilted
    ~15 degrees); the dynamics holds the standing points on the box, where they carry the body weight."""
    path = shared_path("forceplate", "opencap_s4_DJ1.npz")
    truth = refine.load_truth(path)
    result = refine.run(refine.load(path), refine.RunConfig(), truth)
    kin, dyn = result.outputs[2], result.final
    assert dyn.name == "dynamics" and kin.floor.tilt_deg() < 2.0
    (level,) = kin.floor.levels
    toes = truth.joints[:, [CANONICAL.index("l_toe"), CANONICAL.index("r_toe")], 2]
    assert level == pytest.approx(np.median(toes[:60]) - np.median(toes[150:200]), abs=0.03)  # box minus floor
    up = dyn.floor.normal
    standing = slice(20, 60)  # on the box, both feet down
    feet = dyn.floor.height(dyn.motion.select(("l_heel", "l_toe", "r_heel", "r_toe"))[standing])
    on = dyn.contacts.labels[standing]
    assert on.any(axis=1).all() and np.abs(feet[on] - level).max() < 0.01
    weight = (dyn.forces[standing] @ up).sum(axis=1) / (dyn.body.mass * GRAVITY_MPS2)
    assert np.abs(weight.mean() - 1.0) < 0.1
    assert result.metrics["dynamics"]["float_pct"] <= 2.0
