"""DynamicsConfig: the weights and bounds of the centroidal trajectory optimization, with units.

Every cost is a time integral (sum over frames x 1/fps) of a squared residual divided by its scale,
so the trade-offs do not change with the frame rate.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..validate import check_numbers


@dataclass(frozen=True)
class DynamicsConfig:
    """Scales (the residual size that costs as much as one second of a unit residual) and limits.

    com_sigma_m, com_sigma_estimated_m : COM tracking of the kinematic fit, m, for precise and for estimated
        input (the kinematic fit's ``input_precision``: KinematicsConfig.precise_noise_m on its residual; the
        impact rule below follows it too): about that COM's error. On estimated input 4 cm (per-foot vGRF RMSE
        on the 18 noisy walking and running files 17.4 % BW at 2 cm -> 16.0 at 4 cm, 16.1 at 6 cm; at 1 cm the
        forces followed the noise);
        on precise input 1 cm: on the 8 clean force-plate trials of ../shared/data per-foot vGRF RMSE 2 cm -> 1 cm
        better on both feet of every trial but bmclab's right (9.9 -> 10.1 % BW) and the drop jump's right
        (10.7 -> 14.7, its left 17.7 -> 12.1); the 6 walks and runs' mean 10.4 -> 9.6, hamner's 11.0 / 8.2 ->
        9.4 / 6.9. At 5 mm 9.5, but the drop jump's right foot 18.4 and its total force followed the kinematic
        COM; at 2-3 mm its W-MPJPE doubled.
    orientation_sigma_rad : the body's extra rotation beyond the kinematic motion, rad.
    angmom_sigma : angular momentum tracking, kg m^2/s.
    point_sigma_m : stance contact points tracking the kinematic foot points, m.
    force_rate_sigma_bw_s : force smoothness, body weights per second (per contact point).
    smooth_touchdown : the force-rate term also spans touch-down and lift-off (loads rise from 0):
        the better prior for estimated motion, whose contact timing is uncertain by a frame or two;
        off for exact data, where an impact may load a point within one frame.
    jerk_sigma_mps3 : COM jerk, m/s^3.
    impact_speed_mps, impact_s : a touch-down that ends a flight faster than impact_speed_mps (the kinematic
        COM's speed towards the floor) is an impact: from the step into it until impact_s after, the force-rate
        and COM-jerk scales grow by speed / impact_speed_mps, so the landing may load at the rate such a speed
        asks for. Running lands at 0.4-0.8 m/s (unchanged), the drop jump of ../shared/data at 1.9-2.4 m/s.
        Only for precise input (on estimated input the touch-down frame is uncertain by a frame or two, so a
        sharp load would land at the wrong time).
    ends_s, ends_force_rate_scale : over the first and last ends_s of the motion the force-rate scale grows
        ends_force_rate_scale-fold. Near an end the COM tracking sees what a force does over a few frames only,
        so the smoothness prior alone would hold the end forces nearly constant (a smoother's boundary bias:
        the clean drop jump ends 0.11 s into a landing whose plates rise to 330 % BW, and its forces stayed at
        165). On the eight clean force-plate trials of ../shared/data per-foot vGRF RMSE 12.2 / 9.7 -> 11.7 /
        9.1 % BW (mean L / R; gait2354 14.1 / 14.8 -> 11.6 / 11.9, the drop jump's left 21.6 -> 17.9); relaxing
        the COM jerk there as well followed the kinematic COM's noise instead (bmclab right 12.0 -> 13.1).
    force_sigma_bw : regularizer of tangential forces (and the pyramid weights' free direction), body weights.
    mu : friction coefficient: the pyramid's edges lie on the cone |f_t| <= mu f_n, so a force may lean up to
        mu along the floor frame's axes and mu / sqrt 2 between them (the edges at mu / sqrt 2, as before, halved
        that section's area and let the load lean only 0.35 on a diagonal; on the 32 force-plate files per-foot
        vGRF RMSE 16.30 -> 16.28 % BW, per file -1.2 to +2.2 (hamner_subject02_running__world's left 19.3 ->
        21.5), the same IPOPT iterations within 2 but bandai_kick's 58 -> 68).
    toe_pad : how far ahead of the toe point a standing toe's force may act, in heel-toe lengths along the floor
        (the toes' pad: the skeletons' toe point is the toe joint, and push-off loads the toes ahead of it; the
        force plates' centre of pressure reaches 1.11-1.18 heel-toe lengths on three of the eight trials of
        ../shared/data). The optimization places each standing toe's force on its pad, frame by frame; 0: at
        the toe point (a skeleton whose toe point is the foot's tip, as MediaPipe's foot index, may want 0).
    sole_half_width : how far either side of its heel-toe line a standing foot's load may act, in heel-toe lengths
        (the sole's width). The model's two points per foot lie on that line; without it the centre of pressure
        could not leave the line, and the COM's lateral sway, which it steers, was pulled 5-10 mm towards the
        standing foot. The plates' centre of pressure lies within 1-2 cm of the line (5-95 % of loaded frames;
        3-6 cm on opensim_walking2's left plate), 0.15 x 22 cm = 3.3 cm. Clean per-foot vGRF RMSE (8 trials)
        11.7 / 9.1 -> 11.3 / 8.6 % BW (gait2354 11.6 / 11.9 -> 9.4 / 9.6), noisy (20) 17.2 / 15.7 -> 16.8 /
        15.1 (0.3: 11.3 / 8.6, no better). A foot's spread enters the angular dynamics as a moment about its
        axis, bounded by its load (:class:`~refine.dynamics.constraints.SoleMoment`): a lateral offset of the
        force points instead made the torques bilinear and doubled IPOPT's iterations on cmu_131_03. 0: on the
        line.
    quiet_stance_s, quiet_demand_bw, quiet_force_sigma_bw : quiet stance is both feet standing for at least
        quiet_stance_s while the kinematic COM's support demand (low-passed at 2 Hz) stays within quiet_demand_bw
        of body weight (a squat, standing; a walk's double support is shorter, a landing loads more). On
        estimated input there the total force along the floor costs as much per quiet_force_sigma_bw body weights
        as the COM does per com_sigma_m, and the angular momentum is tracked to 0 instead of to the joints' noisy
        one (:class:`~refine.dynamics.costs.QuietStance`): on the three noisy squats of ../shared/data per-foot
        vGRF RMSE 14.2-17.8 -> 6.5-10.3 % BW. At 0.05 BW 5.8-10.5, but the root-relative drop jump's box stance,
        whose recovered path wanders 3 cm, then skated (5.5 % of its contact foot-frames, foot gap 34 mm); at
        0.05 either part alone gave 11.0-13.9 (the force) and 13.9-17.8 (the momentum). The noisy walks, runs and
        drop jumps have no such stance at the plates (the drop jumps' quiet stance is on the box). Off for
        precise input and with quiet_stance_s = inf.
    max_force_bw : upper bound of each point's normal force, body weights.
    timing_rounds : contact-timing refinement rounds (0 = off, the default: on estimated motion the COM's
        second difference is too noisy for its demand test; see :mod:`refine.dynamics.timing`).
    timing_demand_bw : an offered swing frame next to a stance joins it when its point then carries
        more than this (body weights); a stance edge frame carrying less than ``timing_release_bw``
        (and its inner neighbour too) leaves it (see :mod:`refine.dynamics.timing`).
    contact_height_m : a point may only join a stance when the kinematic fit has it this close to the floor.
    max_iterations, tolerance : IPOPT limits (per window).
    flight_min_s, flight_tolerance_m : a flight (no foot contact) of at least ``flight_min_s`` whose
        kinematic COM height leaves the free-fall parabola by more than ``flight_tolerance_m`` RMS is
        held up by something the model lacks (hands on a bar or an obstacle): the stage then refuses
        (:mod:`refine.dynamics.support`). Real flights: under 1 cm; the parkour hangs and vaults of
        ../shared/data: 0.12-1.9 m.
    body_com_sigma_m : how far the body model's COM of a pose may lie from the person's, m (a segment table's
        masses are a population's): the full-body recovery moves the kinematic body the share
        sigma_x^2 / (sigma_x^2 + body_com_sigma_m^2) of the way onto the optimized trajectory, sigma_x the
        kinematic fit's noise (:mod:`refine.dynamics.recovery`). The plates' double-integrated COM lies 2.4-4.3
        mm RMS from the body model's COM of the clean walks of ../shared/data (gait2354, rajagopal,
        opencap walking1, opensim walking2, after a quadratic drift).
    gap_max_m : the largest gap the recovery leaves between the written (optimized) COM and the final joints' own
        COM, and between a standing point's optimized place (where its force acts) and the final one, m (issue 5's
        validity bound on the COM is 1 cm).
    gap_accel_sigma_mps2 : in flight the second difference of that gap costs as much at this acceleration as a
        gap of body_com_sigma_m: the joints' own COM falls freely as the optimized one does (0.5 m/s^2 = 5 % of
        body weight).
    gap_accel_stance_sigma_mps2 : the same in stance, looser: the final joints' implied forces stay within about
        this of the written ones (5 m/s^2 = 50 % of body weight). Without it they jumped where a flight's smoothing
        met the stance: the joints' peak implied GRF on opencap DJ1 820 % of body weight (282 % with it, 295 % after
        the kinematic stage). On the 32 force-plate files the joints' implied force differs from the written one by
        2.0 % of body weight mean instead of 5.3 %, W-MPJPE within 0.11 mm; on 11 mocap_clean clips 9.8 % instead
        of 20 %, W-MPJPE up to 0.8 mm more.
    window_s : the longest motion solved as one NLP, s; longer inputs are solved in windows of this
        length, one after the other, each starting from the previous one's solution at the seam
        (:mod:`refine.dynamics.windows`): cost linear in length, memory bounded.
    overlap_s : how far each window runs past the next one's start, s (its end conditions do not reach
        the frames kept).
    """

    com_sigma_m: float = 0.01
    com_sigma_estimated_m: float = 0.04
    orientation_sigma_rad: float = 0.05
    angmom_sigma: float = 2.0
    point_sigma_m: float = 0.02
    force_rate_sigma_bw_s: float = 20.0
    smooth_touchdown: bool = True
    jerk_sigma_mps3: float = 200.0
    impact_speed_mps: float = 1.0
    impact_s: float = 0.1
    ends_s: float = 0.1
    ends_force_rate_scale: float = 5.0
    force_sigma_bw: float = 2.0
    mu: float = 0.7
    toe_pad: float = 0.3
    sole_half_width: float = 0.15
    quiet_stance_s: float = 0.5
    quiet_demand_bw: float = 0.25
    quiet_force_sigma_bw: float = 0.1
    max_force_bw: float = 8.0
    timing_rounds: int = 0  # off: see refine.dynamics.timing for why
    timing_demand_bw: float = 0.1
    timing_release_bw: float = 0.005
    contact_height_m: float = 0.04
    max_iterations: int = 300
    tolerance: float = 1e-6
    flight_min_s: float = 0.3
    flight_tolerance_m: float = 0.08
    body_com_sigma_m: float = 0.005
    gap_max_m: float = 0.008
    gap_accel_sigma_mps2: float = 0.5
    gap_accel_stance_sigma_mps2: float = 5.0
    window_s: float = 10.0
    overlap_s: float = 1.0

    def __post_init__(self) -> None:
        """A scale or a bound of 0 or below would divide by zero or empty the problem: say which."""
        check_numbers(self, "dynamics", ("toe_pad", "sole_half_width", "ends_s", "timing_rounds", "overlap_s",
                                         "timing_demand_bw", "timing_release_bw"))
