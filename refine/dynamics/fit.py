"""fit_dynamics: kinematic fit -> centroidal trajectory optimization -> full body on it."""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..contacts.schedule import ContactSchedule
from ..errors import StageError
from ..floor import Floor
from ..kinematics import KinematicFit
from ..kinematics.skeleton import Skeleton
from ..motion import Motion
from .config import DynamicsConfig
from .problem import Solution
from .recovery import recover_body
from .reference import GRAVITY_MPS2, Reference
from .support import unsupported_flights
from .timing import refine_timing
from .windows import solve_windows

if TYPE_CHECKING:
    from ..config import RunConfig
    from ..pipeline import StageOutput

log = logging.getLogger(__name__)
LOADED_BW = 0.05  # a point carrying more than this (body weights) counts in the report's toe-pad and sole figures


@dataclass(frozen=True, eq=False)
class DynamicFit:
    """The final motion, its COM (exactly the optimized one; the joints' own body-model COM lies within
    ``DynamicsConfig.gap_max_m`` of it, :mod:`refine.dynamics.recovery`), the contact forces that move it (T, 4, 3)
    N world frame and where each acts (T, 4, 3) (its contact point, across its foot's sole; a toe's also on its
    pad, ahead of the toe),
    the final contact schedule, the floor and the solver's report."""

    motion: Motion
    com: np.ndarray
    forces: np.ndarray
    force_points: np.ndarray
    contacts: ContactSchedule
    floor: Floor
    report: dict[str, Any]

    def __repr__(self) -> str:
        return (f"DynamicFit({self.motion!r}, {self.report.get('status')} after {self.report.get('iterations')} "
                f"iterations, {self.report.get('seconds', 0):.2f} s, peak force {self._peak_bw():.2f} body weights)")

    def _peak_bw(self) -> float:
        mass = self.report.get("mass_kg")
        total = self.forces[..., 2].sum(axis=1).max() if self.forces.size else 0.0
        return float(total / (GRAVITY_MPS2 * mass)) if mass else float("nan")


def fit_dynamics(kinematic_fit: KinematicFit, config: DynamicsConfig | None = None, mass: float = 70.0,
                 sex: str = "male") -> DynamicFit:
    """Solve the centroidal trajectory optimization (:mod:`refine.dynamics.problem`) on the kinematic
    fit, refine the contact timing, and bring the full body onto the result.

    Raises :class:`~refine.errors.StageError` when a flight phase is held up by a support the model
    lacks (:mod:`refine.dynamics.support`) or IPOPT does not reach a solution.
    """
    config = config or DynamicsConfig()
    t0 = time.perf_counter()
    fit = kinematic_fit
    ref = Reference.from_motion(fit.motion, fit.contacts, fit.floor, mass, sex)
    # the kinematic fit's verdict on the input's precision (one gate for both stages); an estimate's COM is tracked
    # more loosely; impacts only on precise input (an estimate's touch-down frames are uncertain by a frame or two)
    # that lands fast somewhere, otherwise none at all, which also keeps the COM-jerk cost's Hessian a folded constant;
    # the quiet-stance prior only on an estimate that stands quietly somewhere (precise input tracks its own COM)
    precise = fit.report.get("input_precision") == "precise"
    if not precise:
        config = dataclasses.replace(config, com_sigma_m=config.com_sigma_estimated_m)
    if not (precise and any(v > config.impact_speed_mps for _, v in ref.landings(ref.contacts))):
        config = dataclasses.replace(config, impact_speed_mps=math.inf)
    quiet = 0 if precise else int(ref.quiet(ref.contacts, config.quiet_stance_s, config.quiet_demand_bw).sum())
    if not quiet:  # no quiet stance: no such cost in the problem
        config = dataclasses.replace(config, quiet_stance_s=math.inf)
    held = unsupported_flights(ref, config.flight_min_s, config.flight_tolerance_m)
    if held:
        spans = ", ".join(f"{f.start / ref.fps:.2f}-{f.stop / ref.fps:.2f} s ({100 * f.rms_m:.0f} cm off)"
                          for f in held)
        raise StageError(f"dynamics: no foot touches the floor at {spans}, yet the body does not fall like a free "
                         "body there: something else holds it up (hands on a bar or an obstacle?), which the "
                         "feet-only model cannot explain; the kinematic result is kept. Check the contact labels "
                         "(refine run --stages contacts) if the feet were on the floor")
    sol, problem = solve_windows(ref, config)
    if not sol.success:
        where = f" in window {sol.report['window']}" if "window" in sol.report else ""
        raise StageError(f"dynamics: IPOPT stopped with {sol.report['status']} after {sol.report['iterations']} "
                         f"iterations{where}; the kinematic result is kept. {_failure_hint(sol.report['status'], fit)}")
    first = sol.report
    if ref.n_frames == problem.T:
        sol, moves = refine_timing(problem, sol, config)
    else:
        moves = []
        if config.timing_rounds:
            log.warning("dynamics: the contact-timing loop runs on one window only; skipped for this %d-window "
                        "input", sol.report["windows"])
    motion, gaps = recover_body(fit.motion, fit.skeleton, ref, sol, fit.report.get("fit_noise_m", math.inf), config)
    ahead, beside = _offsets(sol, ref.frame[:, 2])
    report = {"status": sol.report["status"], "iterations": first["iterations"], "objective": sol.report["objective"],
              "windows": first.get("windows", 1), "window_frames": first.get("window_frames", ref.n_frames),
              "input_precision": "precise" if precise else "estimated", "com_sigma_m": config.com_sigma_m,
              "mass_kg": mass,
              "costs": sol.report["costs"], "variables": first["variables"], "constraints": first["constraints"],
              "build_seconds": problem.build_seconds, "solve_seconds": first["seconds"],
              "timing_moves": moves, "timing_rounds": len({m["round"] for m in moves}),
              "seconds": time.perf_counter() - t0, "theta_max_deg": float(np.degrees(np.abs(sol.theta).max())),
              "com_shift_mean_m": float(np.linalg.norm(sol.com - ref.com, axis=1).mean()),
              "impacts": [{"frame": t, "speed_mps": v} for t, v in ref.landings(sol.contacts)
                          if v > config.impact_speed_mps], "quiet_stance_frames": quiet,
              "toe_pad_mean_m": float(ahead.mean()) if ahead.size else 0.0,
              "toe_pad_max_m": float(ahead.max()) if ahead.size else 0.0,
              "sole_offset_mean_m": float(beside.mean()) if beside.size else 0.0,
              "sole_offset_max_m": float(beside.max()) if beside.size else 0.0, **gaps}
    log.info("dynamics: %s after %d iterations (%d timing moves), %.2f s; the body %.0f %% of the way onto it, COM "
             "gap %.1f mm mean, foot gap %.1f mm mean", report["status"], report["iterations"], len(moves),
             report["seconds"], 100 * gaps["recovery_pull"], 1000 * gaps["com_gap_mean_m"],
             1000 * gaps["foot_gap_mean_m"])
    source = fit.contacts.source + (" (dynamics timing)" if moves else "")
    schedule = ContactSchedule(sol.contacts, fit.contacts.scores, source)
    return DynamicFit(motion, sol.com, sol.forces, sol.force_points, schedule, fit.floor, report)


INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed")  # IPOPT statuses of a local infeasibility


def _failure_hint(status: str, fit: KinematicFit) -> str:
    """What to try after IPOPT's ``status``: more iterations when it ran out of them; otherwise the contacts and
    the floor, which fix the problem's bounds (an infeasible problem: no motion obeys the dynamics on them)."""
    if status == "Maximum_Iterations_Exceeded":
        return "Try a larger [dynamics] max_iterations"
    levels = len(fit.floor.levels)
    floor = (f"the floor of {levels + 1} levels the kinematic fit found (stairs or a box? a ramp is outside the "
             f"model)" if levels else "the fitted floor")
    found = ("It found no motion within its bounds that obeys the dynamics: " if status in INFEASIBLE else "")
    return f"{found}check the contact labels and {floor} (refine run --stages contacts,kinematics writes them)"


def _offsets(sol: Solution, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How far the loaded toes' forces act ahead of their points along the foot (the pad), and the loaded feet's
    beside the heel-toe line (|across the sole|), m: one value per loaded toe-frame, and per loaded foot-frame."""
    foot = sol.points[:, 1::2] - sol.points[:, 0::2]
    along = foot / np.maximum(np.linalg.norm(foot, axis=2, keepdims=True), 1e-9)
    across = np.cross(normal, along)
    off = sol.force_points - sol.points
    toe = sol.forces_bw[:, 1::2, 2] > LOADED_BW
    heel = sol.forces_bw[:, 0::2, 2] > LOADED_BW
    side = np.einsum("tfa,tfa->tf", np.where(heel[..., None], off[:, 0::2], off[:, 1::2]), across)
    return np.einsum("tfa,tfa->tf", off[:, 1::2], along)[toe], np.abs(side)[heel | toe]


def dynamics_stage(prev: StageOutput, config: RunConfig) -> StageOutput:
    """The pipeline stage: needs the kinematics stage's output (a constant-length skeleton)."""
    if prev.name != "kinematics":
        raise StageError("the dynamics stage needs the kinematics stage before it "
                         "(--stages contacts,kinematics,dynamics)")
    fit = KinematicFit(prev.motion, Skeleton.from_joints(prev.motion.joints), prev.floor, prev.contacts, prev.solver)
    dyn = fit_dynamics(fit, config.dynamics, prev.body.mass, config.sex)
    return dataclasses.replace(prev, name="dynamics", motion=dyn.motion, contacts=dyn.contacts, com=dyn.com,
                               forces=dyn.forces, force_points=dyn.force_points, solver=dyn.report)
