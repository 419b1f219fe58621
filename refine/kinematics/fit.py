"""fit_kinematics: input motion + contacts -> one articulated body on a fitted floor."""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..body import body_and_com
from ..contacts.schedule import ContactSchedule
from ..floor import Floor, fit_floor, fit_plane, statics_up
from ..gaps import nan_runs
from ..motion import Motion
from ..signal import lowpass
from .camera import BEARING_FOCAL_PX, Keypoints, bearings_of, keypoints_of
from .skeleton import IDX, Skeleton
from .solve import FOOT, KinematicsConfig, Terms
from .windows import solve_windows

if TYPE_CHECKING:
    from ..config import RunConfig
    from ..pipeline import StageOutput

log = logging.getLogger(__name__)
PELVIS = IDX["pelvis"]
SYNTHESIZED_WEIGHT = 0.3  # data weight of joints the input lacked (they follow the default posture loosely)


@dataclass(frozen=True, eq=False)
class KinematicFit:
    """The refined motion, its skeleton, floor and contacts (labels the floor disowned dropped), and
    the solver's report."""

    motion: Motion
    skeleton: Skeleton
    floor: Floor
    contacts: ContactSchedule
    report: dict[str, Any]

    def __repr__(self) -> str:
        return (f"KinematicFit({self.motion!r}, {self.report.get('status')} in {self.report.get('seconds', 0):.2f} s, "
                f"floor tilt {self.floor.tilt_deg():.2f} deg, {len(self.floor.levels)} raised level(s), "
                f"{self.report.get('contacts_dropped', 0)} contact labels dropped)")


def _floor_from(x: np.ndarray, contacts: np.ndarray, prior_up: np.ndarray | None = None) -> Floor:
    """The floor (and raised levels, :func:`refine.floor.fit_floor`) under the planted points of x; tilted
    towards ``prior_up`` along directions they do not span."""
    pts = x[:, FOOT][contacts]
    if len(pts) < 3:
        low = x[:, FOOT].reshape(-1, 3)
        normal, point = fit_plane(low[low[:, 2] <= np.quantile(low[:, 2], 0.1)])
        return Floor(normal, point, "huber plane on the lowest foot points of the kinematic fit")
    normal, point, levels = fit_floor(pts, prior_up=prior_up)
    what = f" and {len(levels)} raised level(s)" if levels else ""
    return Floor(normal, point, f"huber plane on planted points of the kinematic fit{what}", levels)


def vertical_noise(x: np.ndarray, y: np.ndarray, up: np.ndarray, weights: np.ndarray) -> float:
    """The first pass's robust residual scale along ``up``, metres: 1.4826 median |n . (r_tj - r_t,pelvis)|,
    r = x - y, over the joints of weight >= 0.5 (measured ones). The residual of a constant-length skeleton
    sees the input's noise: 2-4 mm on ../shared/data/forceplate mocap, 21-26 mm on forceplate_noisy, 10-27 mm
    on the MediaPipe estimates, whose errors keep the bones nearly rigid (hence KinematicsConfig's 6 sigma)."""
    r = ((x - x[:, [PELVIS]]) - (y - y[:, [PELVIS]])) @ up
    r = r[(weights >= 0.5) & np.isfinite(r)]
    return float(1.4826 * np.median(np.abs(r))) if r.size else 0.0


def initial_path(rel: np.ndarray, contacts: np.ndarray, fps: float) -> np.ndarray:
    """Root path (T, 3) that keeps planted points still, for input without a global path.

    Horizontally, root velocity = minus the mean horizontal velocity of the points in contact (relative
    to the pelvis), integrated from the origin. Vertically, root height = minus the mean height of the
    points in contact (relative to the pelvis), so that they stand at height 0: a squat lowers the
    pelvis instead of lifting the feet. Frames without contact take values interpolated between their
    neighbours: the velocity horizontally (a ballistic phase keeps its momentum), the height vertically
    (the floor term of the later passes shapes the flight)."""
    v = np.gradient(rel[:, FOOT, :2], axis=0) * fps  # (T, 4, 2)
    n = contacts.sum(axis=1)
    have = n > 0
    path = np.zeros((len(rel), 3))
    if have.any():
        t = np.arange(len(rel))
        mean_v = -(v * contacts[..., None]).sum(axis=1)[have] / n[have, None]
        for a in range(2):
            path[:, a] = np.cumsum(np.interp(t, t[have], mean_v[:, a])) / fps
        height = -(rel[:, FOOT, 2] * contacts).sum(axis=1)[have] / n[have]
        path[:, 2] = np.interp(t, t[have], height)
    return path - path[0]


def lifted_stance_edges(labels: np.ndarray, heights: np.ndarray, lift: float) -> np.ndarray:
    """(T, 4) the frames at either end of each stance of ``labels`` (T, 4) whose point stands more than ``lift``
    above its own level in that stance (the median of ``heights`` (T, 4) over it), from each end inwards up to
    the first frame that does not: the stance's core is kept whatever its ends do."""
    lifted = np.zeros(labels.shape, dtype=bool)
    for i in range(labels.shape[1]):
        for a, b in nan_runs(labels[:, i]):
            h = heights[a:b, i]
            above = h > np.nanmedian(h) + lift if np.isfinite(h).any() else np.zeros(b - a, dtype=bool)
            if above.all():
                continue
            first, last = int(np.argmin(above)), b - a - int(np.argmin(above[::-1]))
            lifted[a:a + first, i] = lifted[a + last:b, i] = True
    return lifted


def _onto_input_path(q: np.ndarray, x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Parameters q whose poses x (T, J, 3) are each moved by the mean of y - x over the joints the input has
    (weights w (T, J)): the poses kept, the input's path taken."""
    seen = np.isfinite(y).all(axis=-1)
    w = np.where(seen, w, 0.0)
    total = w.sum(axis=1, keepdims=True)
    moved = q.copy()
    moved[:, :3] += np.divide((w[..., None] * np.where(seen[..., None], y - x, 0.0)).sum(axis=1), total,
                              out=np.zeros((len(q), 3)), where=total > 0)
    return moved


def _huber_weights(x: np.ndarray, y: np.ndarray, delta: float) -> np.ndarray:
    e = np.linalg.norm(x - y, axis=-1)
    return np.where(e <= delta, 1.0, delta / np.maximum(e, 1e-12))


def _image_terms(image: Keypoints | None, x: np.ndarray, config: KinematicsConfig, solve: int) -> Keypoints | None:
    """The image term of the ``solve``-th solve (0: the first) from the pose x (T, J, 3): a root-relative input's
    camera translation refitted to x; each keypoint's weight scaled by sigma_px / sqrt(sigma_px^2 +
    (f sigma_model / z)^2), the pixel noise and the model's error in metres seen at the point's depth z in x (a
    point near the camera does not pin the body to a fraction of a millimetre) and Huber-weighted by its pixel
    error at x; and from solve ``image_depth_solves`` on, projected at the depths of x."""
    if image is None:
        return None
    camera = image.camera.fitted_to(x, image.uv, image.weight)
    z = np.maximum(camera.coordinates(x)[..., 2], 1e-3)
    model_px = camera.intrinsics[:2].mean() * config.reprojection_model_m / z
    weight = image.weight * config.reprojection_sigma_px / np.hypot(config.reprojection_sigma_px, model_px)
    weight = weight * _huber_weights(camera.project(x)[0], image.uv, config.huber_px)
    return Keypoints(camera, image.uv, weight, z if solve >= config.image_depth_solves else None)


def _image_mismatch(image: Keypoints, start: np.ndarray, config: KinematicsConfig) -> str | None:
    """Why the keypoints cannot be this camera's view of the joints, or None: the starting pose (with a
    root-relative input's translation fitted) projects farther from them than ``image_mismatch_diagonals``
    image diagonals (median over points), as when the joints are not in the camera's coordinates."""
    camera = image.camera.fitted_to(start, image.uv, image.weight)
    error = camera.error_px(start, image.uv, image.weight, np.median)
    if np.isnan(error):
        return "no keypoint in front of the camera"
    diagonal = 2 * float(np.hypot(*camera.intrinsics[2:]))
    if error > config.image_mismatch_diagonals * diagonal:
        return (f"the joints project {error:.0f} px from their keypoints (median; the image diagonal is "
                f"{diagonal:.0f} px): they are not this camera's coordinates")
    return None


def _image_report(image: Keypoints | None, motion: Motion, x: np.ndarray, bearings: bool) -> dict[str, Any]:
    """Mean reprojection error (pixels) of the fit, and of the input when it has its global path; for a
    camera-frame input's bearings, the fit's mean angle from them (milliradians)."""
    if image is None:
        return {}
    if bearings:
        error_rad = image.camera.error_px(x, image.uv, image.weight) / BEARING_FOCAL_PX
        return {"image": {"bearings": True, "bearing_error_mrad": 1000 * error_rad}}
    camera = image.camera.fitted_to(x, image.uv, image.weight)
    out = {"reprojection_px": camera.error_px(x, image.uv, image.weight),
           "camera_translation_m": camera.translation.tolist(),
           "camera_translation_from": "the input frame" if camera.fixed else "fitted to the keypoints"}
    if camera.fixed:
        out["input_reprojection_px"] = camera.error_px(motion.joints, image.uv, image.weight)
    return {"image": out}


def fit_kinematics(motion: Motion, contacts: ContactSchedule, config: KinematicsConfig | None = None) -> KinematicFit:
    """Fit a constant-length, symmetric skeleton to ``motion`` that stands on a fitted floor with its
    contacting points planted (see :mod:`refine.kinematics.solve` for the terms). With image keypoints and
    intrinsics (``motion.extras``, :mod:`refine.kinematics.camera`) the joints are also pulled onto the keypoints;
    without them, a camera-frame input's joints keep their bearings from its camera (``config.bearings``)."""
    config = config or KinematicsConfig()
    t0 = time.perf_counter()
    y = motion.joints
    if motion.root_relative:
        y = y - motion["pelvis"][:, None]
    skel = Skeleton.from_joints(motion.joints)
    base_w = np.where(motion.synthesized[None, :], SYNTHESIZED_WEIGHT, np.clip(motion.confidence, 0.2, 1.0))
    keypoint_w = np.where(motion.synthesized[None, :], 0.0, base_w)  # no keypoint of a made-up joint
    image = keypoints_of(motion, keypoint_w)
    bearings = image is None and config.bearings
    if bearings:
        image = bearings_of(motion, keypoint_w)
        bearings = image is not None
        if bearings:  # held across its camera's rays by them, along the rays by its planted feet (KinematicsConfig)
            config = dataclasses.replace(config, absolute_weight=config.absolute_weight_bearings)
    labels = contacts.labels.copy()
    start = lowpass(motion.joints, motion.fps, config.smooth_cutoff_hz)  # a smooth start: fewer iterations
    if motion.root_relative:
        start = start - start[:, [0]] + initial_path(y, labels, motion.fps)[:, None]
    image_off = None if image is None or bearings else _image_mismatch(image, start, config)
    if image_off is not None:
        log.warning("image keypoints not used: %s (check --intrinsics and the file's frame)", image_off)
        image = None
    # a root-relative input's path is carried by nothing but its planted feet, and a label on a foot that still
    # moves as it lands or leaves (a run's touch-down and toe-off) held that foot still by slowing the whole body
    # through the flight: its first pass leaves those steps free, so it finds the flight's speed; the later passes
    # hold them, starting from that path (a root-relative run's flights 2.86 -> 3.07 m/s, the truth's 3.5 at the
    # input's scale; W-MPJPE after one similarity alignment 204 -> 132 mm)
    terms = Terms(y, base_w.copy(), motion.root_relative, motion.fps, labels, config=config,
                  image=_image_terms(image, start, config, 0),
                  free_flights=motion.root_relative)
    probe = dataclasses.replace(terms, config=dataclasses.replace(config,
                                                                   max_iterations=config.precision_probe_iterations))
    q, rep1 = solve_windows(skel, skel.initial_params(start), probe)

    def measured(q: np.ndarray) -> tuple[np.ndarray, Floor, float]:  # the pose, its floor, its vertical residual
        x, _ = skel.forward(q)
        floor = _floor_from(x, labels)
        return x, floor, vertical_noise(x, y, floor.normal, base_w)

    x, floor, noise = measured(q)
    precise = noise < config.precise_noise_m
    # a precise input's path is its own: the next pass holds it, starting on it (the first pass lets the planted
    # feet bend it); any other input's first pass (an estimate's, a root-relative one's) goes on to convergence.
    # The floor checks: a root-relative input's heights here are the start path's guess, an input with its path
    # has them as precise as its joints
    if precise and not motion.root_relative:
        config = dataclasses.replace(config, absolute_weight=config.absolute_weight_precise)
        q = _onto_input_path(q, x, y, base_w)
    elif rep1["status"] == "max_iterations":
        q, more = solve_windows(skel, q, terms, rep1.get("mu"))  # as if never stopped (one window: exactly)
        rep1 = {**more, "iterations": rep1["iterations"] + more["iterations"]}
        x, floor, noise = measured(q)
    drop_above, lift = config.drop_contact_above_m, math.inf
    if not motion.root_relative:
        drop_above = float(np.clip(config.drop_contact_noise * noise, config.drop_contact_min_m, drop_above))
        lift = max(config.drop_contact_noise * noise, config.edge_lift_min_m)
    high = labels & (floor.clearance(x[:, FOOT]) > drop_above)
    disowned = high | lifted_stance_edges(labels, floor.clearance(y[:, FOOT]), lift)
    labels = labels & ~disowned
    # where the feet cannot show the floor's tilt (across a walk; both ways under feet that stay in place), an
    # estimate's floor is level under the gravity its statics show (its quiet stance, or its steps: a world-frame
    # estimate's up is off by a few degrees); a precise input keeps its own up (a capture floor is level). Any mass
    # will do: the total does not move the COM.
    up = None if precise else statics_up(body_and_com(x, motion.joint_names, 70.0)[1], x[:, FOOT], labels,
                                            motion.fps)
    floor = _floor_from(x, labels, up)
    reports = [rep1]
    for solve in range(1, config.irls_rounds + 1):
        w = base_w * _huber_weights(x - x[:, [PELVIS]], y - y[:, [PELVIS]], config.huber_m)  # on the shape
        terms = Terms(y, w, motion.root_relative, motion.fps, labels, floor.normal, floor.point, config,
                      support=floor.support_under(x[:, FOOT]), image=_image_terms(image, x, config, solve))
        q, rep = solve_windows(skel, q, terms)
        reports.append(rep)
        x, _ = skel.forward(q)
        clearance = floor.clearance(x[:, FOOT])
        far = labels & (clearance > config.drop_held_above_m)  # held up by the other terms
        labels, disowned = labels & ~far, disowned | far
        if motion.root_relative and solve < config.irls_rounds:  # its first pass's heights were the start path's
            # guess: a label they disowned comes back where this pass, held by the labels kept, has the point on its
            # support, and the next pass pins it (a drop jump's last frame, landing: without it the forces fell to 0)
            back = high & (clearance <= config.drop_held_above_m)
            labels, disowned, high = labels | back, disowned & ~back, high & ~back
        floor = _floor_from(x, labels, up)
    refined = motion.with_joints(x, root_relative=False)
    report = {"status": reports[-1]["status"], "passes": reports, "seconds": time.perf_counter() - t0,
              "contacts_dropped": int(disowned.sum()), "fit_noise_m": noise, "contact_drop_above_m": drop_above,
              "input_precision": "precise" if precise else "estimated",
              "bone_lengths_m": skel.lengths, "hip_width_m": skel.hip_width,
              "floor_tilt_deg": floor.tilt_deg(), "floor_levels_m": list(floor.levels),
              "floor_statics_up": None if up is None else up.tolist(),
              **_image_report(image, motion, x, bearings), **({"image": {"off": image_off}} if image_off else {})}
    log.info("kinematic fit: %s after %d+%d iterations, %.2f s, %d contact point-frames dropped (more than %.0f mm "
             "above the floor)", report["status"], rep1["iterations"], sum(r["iterations"] for r in reports[1:]),
             report["seconds"], report["contacts_dropped"], 1000 * drop_above)
    checked = ContactSchedule(labels, contacts.scores, contacts.source + " (floor-checked)")
    return KinematicFit(refined, skel, floor, checked, report)


def kinematics_stage(prev: StageOutput, config: RunConfig) -> StageOutput:
    fit = fit_kinematics(prev.motion, prev.contacts, config.kinematics)
    m = fit.motion
    body, com = body_and_com(m.joints, m.joint_names, prev.body.mass, config.sex)
    return dataclasses.replace(prev, name="kinematics", motion=m, contacts=fit.contacts, floor=fit.floor, body=body,
                               com=com, solver=fit.report)
