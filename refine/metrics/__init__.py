"""Metrics of DESIGN 3.4 for any stage's output, with and without ground truth."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..contacts import ContactSchedule
from ..floor import Floor
from ..motion import Motion
from ..skeletons import CANONICAL_JOINTS, CONTACT_POINTS
from .accuracy import bone_errors, f1, horizontal_force_rmse, joint_errors, sequence_rotation, series_agreement
from .forces import GRAVITY_MPS2, force_metrics, implied_force
from .plausibility import Thresholds, foot_metrics
from .truth import Truth, load_truth

__all__ = ["Thresholds", "Truth", "compute_metrics", "load_truth"]
FEET_MASK = np.array([n in CONTACT_POINTS for n in CANONICAL_JOINTS])


def compute_metrics(motion: Motion, floor: Floor, contacts: ContactSchedule, com: np.ndarray, mass: float,
                    forces: np.ndarray | None = None, truth: Truth | None = None,
                    th: Thresholds | None = None, body_com: np.ndarray | None = None) -> dict[str, Any]:
    """Every figure of DESIGN 3.4 for one motion, as a flat dict of numbers (NaN where undefined; with a truth,
    also the per-bone dict ``bone_errors_sim_pct``).

    ``body_com``: the body model's COM of the joints where it is not ``com`` (the dynamics stage writes the
    optimized COM): the implied-force figures (ballistic, implied GRF) are then the joints', and the gap between
    the two is reported.

    Float and skate use ``contacts`` (the stage's own labels, named in ``contact_labels``); with a
    truth that has contacts, ``*_truth_labels`` variants use the measured ones, and contact F1 is
    counted where the measured label is valid (a force plate only sees a foot while it stands on it).
    """
    th = th or Thresholds()
    pts = motion.select(CONTACT_POINTS)
    out: dict[str, Any] = {"contact_labels": contacts.source, "fps": motion.fps, "frames": motion.n_frames}
    out.update(foot_metrics(pts, motion.fps, floor, contacts.feet, th))
    out.update(force_metrics(com, motion.fps, mass, contacts.flight, forces, contacts.labels, th.friction_mu,
                             floor.normal, body_com))
    if truth is None:
        return out
    if truth.joints.shape[0] != motion.n_frames:
        raise ValueError(f"truth has {truth.joints.shape[0]} frames, the motion {motion.n_frames}")
    both = truth.present & motion.measured()
    out.update(joint_errors(motion.joints, truth.joints, both, FEET_MASK, floor.normal))
    out.update(bone_errors(np.where(both[:, None], motion.joints, np.nan), truth.joints, CANONICAL_JOINTS))
    if truth.contact is not None:
        tc, ok = truth.contact, truth.contact_valid
        out["contact_f1_left"] = f1(contacts.feet[ok[:, 0], 0], tc[ok[:, 0], 0])
        out["contact_f1_right"] = f1(contacts.feet[ok[:, 1], 1], tc[ok[:, 1], 1])
        truth_feet = foot_metrics(pts, motion.fps, floor, tc, th)
        out["float_pct_truth_labels"] = truth_feet["float_pct"]
        out["skate_pct_truth_labels"] = truth_feet["skate_pct"]
    if truth.grf is not None:
        t_mass = truth.mass if np.isfinite(truth.mass) else mass
        bw, t_bw = mass * GRAVITY_MPS2, t_mass * GRAVITY_MPS2
        valid = truth.grf_valid if truth.grf_valid is not None else np.isfinite(truth.grf[..., 2])
        t_total = np.where(valid.all(axis=1), np.nansum(truth.grf[..., 2], axis=1), np.nan) / t_bw
        up = floor.normal / np.linalg.norm(floor.normal)
        net = implied_force(com, motion.fps, mass, up)
        net[[0, -1]] = np.nan
        for key, val in series_agreement(net @ up / bw, t_total, 1.0).items():
            out[f"vgrf_total_{key}"] = val
        # along the floor: braking, propulsion and sway, in the truth's axes by W-MPJPE's rigid alignment
        rotation = sequence_rotation(motion.joints, truth.joints, both)
        if rotation is not None:
            t_xy = np.where(valid.all(axis=1)[:, None], np.nansum(truth.grf[..., :2], axis=1), np.nan)
            out["hgrf_total_rmse_pct_bw"] = horizontal_force_rmse(net / bw, up, rotation, t_xy / t_bw, 1.0)
        if forces is not None and np.any(forces):
            for side, sl in (("left", slice(0, 2)), ("right", slice(2, 4))):
                k = 0 if side == "left" else 1
                ours = (forces[:, sl] @ up).sum(axis=1) / bw
                theirs = np.where(valid[:, k], truth.grf[:, k, 2], np.nan) / t_bw
                for key, val in series_agreement(ours, theirs, 1.0).items():
                    out[f"vgrf_{side}_{key}"] = val
    return out
