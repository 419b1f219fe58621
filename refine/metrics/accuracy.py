"""Accuracy against ground truth: aligned joint errors, bone lengths, GRF agreement, contact F1."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..body import estimate_bone_lengths
from ..floor import tilt_from_up_deg


def similarity(src: np.ndarray, dst: np.ndarray, scale: bool = False) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) minimising sum |s R src_i + t - dst_i|^2 over points (N, 3) (Umeyama); R a proper rotation,
    s = 1 unless ``scale``."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(b.T @ a)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / np.sum(a * a)) if scale else 1.0
    return s, R, mu_d - s * mu_s @ R.T


def align(src: np.ndarray, dst: np.ndarray, scale: bool = False) -> np.ndarray:
    """``src`` (N, 3) under the rigid (or similarity) map that best fits it to ``dst`` (:func:`similarity`)."""
    s, R, t = similarity(src, dst, scale)
    return s * src @ R.T + t


def _measured_frames(pred: np.ndarray, truth: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pred and truth (F, J', 3) over ``joints`` (mask (J,)), in the frames where the truth has all of them."""
    p, t = pred[:, joints], truth[:, joints]
    ok = np.isfinite(t).all(axis=(1, 2))
    return p[ok], t[ok]


def sequence_rotation(pred: np.ndarray, truth: np.ndarray, joints: np.ndarray) -> np.ndarray | None:
    """R (3, 3) of the one rigid alignment of the whole sequence (pred's axes -> the truth's) that W-MPJPE uses,
    over ``joints`` (mask (J,)); None when the truth has no frame with all of them."""
    p, t = _measured_frames(pred, truth, joints)
    return similarity(p.reshape(-1, 3), t.reshape(-1, 3))[1] if len(p) else None


def horizontal_force_rmse(force: np.ndarray, up: np.ndarray, rotation: np.ndarray, truth_xy: np.ndarray,
                          scale: float) -> float:
    """RMSE over the frames where both are finite, in units of ``scale`` x100 (%), of the vector error
    |h_t - h*_t| of the force along the floor: h = R (F - (F . n) n), the component of F (T, 3) normal to our up n
    turned into the truth's axes (its x, y), against the truth's (T, 2) (+Z up)."""
    n = np.asarray(up) / np.linalg.norm(up)
    ours = ((force - (force @ n)[:, None] * n) @ rotation.T)[:, :2]
    err = np.linalg.norm(ours - truth_xy, axis=1)
    err = err[np.isfinite(err)]
    return float(100 * np.sqrt(np.mean(err**2)) / scale) if err.size >= 3 else float("nan")


def joint_errors(pred: np.ndarray, truth: np.ndarray, joints: np.ndarray, feet: np.ndarray,
                 floor_normal: np.ndarray | None = None) -> dict[str, float]:
    """W-MPJPE (one rigid alignment of the whole sequence), its similarity variant, PA-MPJPE
    (per-frame similarity alignment) and the feet error, in millimetres, over ``joints`` (mask (J,)).
    Frames where the truth is not finite for those joints are left out. With ``floor_normal`` (the floor
    fitted in pred's frame), also its angle in degrees from the truth's up (+Z) once turned by that rigid
    alignment (:func:`refine.floor.tilt_from_up_deg` of R n).
    """
    p, t = _measured_frames(pred, truth, joints)
    if len(p) == 0:
        return {}
    flat_p, flat_t = p.reshape(-1, 3), t.reshape(-1, 3)
    _, R, shift = similarity(flat_p, flat_t)
    rigid = (flat_p @ R.T + shift).reshape(p.shape)
    sim = align(flat_p, flat_t, scale=True).reshape(p.shape)
    per = np.stack([align(pf, tf, scale=True) for pf, tf in zip(p, t, strict=True)])
    feet_idx = feet[joints]
    err = lambda a: float(1000 * np.mean(np.linalg.norm(a - t, axis=-1)))  # noqa: E731
    out = {"w_mpjpe_mm": err(rigid), "w_mpjpe_sim_mm": err(sim), "pa_mpjpe_mm": err(per)}
    if feet_idx.any():
        out["feet_error_mm"] = float(1000 * np.mean(np.linalg.norm(rigid[:, feet_idx] - t[:, feet_idx], axis=-1)))
    if floor_normal is not None:
        out["floor_normal_error_deg"] = tilt_from_up_deg(R @ floor_normal)
    return out


def bone_errors(pred: np.ndarray, truth: np.ndarray, names: Sequence[str]) -> dict[str, float | dict[str, float]]:
    """Bone-length error against the truth, % of the truth's length: per bone, and its mean |.| and max |.|.

    A bone's length is its median over frames, left and right averaged (:func:`estimate_bone_lengths`).
    ``*_sim`` figures first divide every length by one common scale s, the median ratio pred / truth (reported
    as ``bone_scale``): a monocular input fixes its size only up to such a scale, as the similarity-aligned
    W-MPJPE allows. Bones the truth lacks are left out.
    """
    lp, lt = estimate_bone_lengths(pred, names), estimate_bone_lengths(truth, names)
    # sided bones are left/right averaged: one entry each (the left one's), named without the side ("hip-knee")
    keys = [k for k in lt if not any(j.startswith("r_") for j in k.split("-"))
            and np.isfinite(lt[k]) and lt[k] > 0 and np.isfinite(lp.get(k, np.nan))]
    if not keys:
        return {}
    ratio = np.array([lp[k] / lt[k] for k in keys])
    scale = float(np.median(ratio))
    raw, sim = 100 * (ratio - 1), 100 * (ratio / scale - 1)
    return {"bone_error_pct": float(np.mean(np.abs(raw))), "bone_error_max_pct": float(np.max(np.abs(raw))),
            "bone_error_sim_pct": float(np.mean(np.abs(sim))), "bone_error_sim_max_pct": float(np.max(np.abs(sim))),
            "bone_scale": scale,
            "bone_errors_sim_pct": {"-".join(j.removeprefix("l_") for j in k.split("-")): float(e)
                                    for k, e in zip(keys, sim, strict=True)}}


def f1(pred: np.ndarray, truth: np.ndarray) -> float:
    tp = float(np.sum(pred & truth))
    fp = float(np.sum(pred & ~truth))
    fn = float(np.sum(~pred & truth))
    return 2 * tp / (2 * tp + fp + fn) if tp + fp + fn > 0 else 1.0


def series_agreement(pred: np.ndarray, truth: np.ndarray, scale: float) -> dict[str, float]:
    """RMSE (in units of ``scale``, x100 for %) and Pearson r of two series over their valid samples."""
    ok = np.isfinite(pred) & np.isfinite(truth)
    if ok.sum() < 3:
        return {}
    p, t = pred[ok], truth[ok]
    r = float(np.corrcoef(p, t)[0, 1]) if np.std(p) > 0 and np.std(t) > 0 else float("nan")
    return {"rmse_pct_bw": float(100 * np.sqrt(np.mean((p - t) ** 2)) / scale), "r": r}
