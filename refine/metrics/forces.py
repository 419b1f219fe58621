"""Forces: what the motion's centre of mass implies, and checks on reported contact forces."""

from __future__ import annotations

import numpy as np

from ..signal import com_acceleration

GRAVITY_MPS2 = 9.81
Z_UP = np.array([0.0, 0.0, 1.0])


def implied_force(com: np.ndarray, fps: float, mass: float, up: np.ndarray = Z_UP) -> np.ndarray:
    """Net external force the motion needs, F = m (c'' - g), (T, 3) N, with g = -9.81 m/s^2 ``up``
    (the floor's normal: people stand on level floors, whatever the input's axes)."""
    return mass * (com_acceleration(com, fps) + GRAVITY_MPS2 * np.asarray(up) / np.linalg.norm(up))


def force_metrics(com: np.ndarray, fps: float, mass: float, flight: np.ndarray,
                  forces: np.ndarray | None = None, contacts: np.ndarray | None = None,
                  mu: float = 0.7, up: np.ndarray = Z_UP, body_com: np.ndarray | None = None) -> dict[str, float]:
    """Implied GRF mean/max over supported frames and ballistic share over flight frames, % body weight, of
    ``body_com`` (the body model's COM of the joints) where given, else of ``com``.

    With reported ``forces`` (T, 4, 3) (dynamics stage): residual |sum f - m (c'' - g)| mean/max (with
    ``body_com`` also the joints' residual, the same forces against the joints' own COM),
    friction-pyramid violations (tangential component larger than mu x normal component, normal
    along ``up``) and unilateral ones (% of stance point-frames), force in swing (N).
    """
    bw = mass * GRAVITY_MPS2
    up = np.asarray(up) / np.linalg.norm(up)
    F = implied_force(com, fps, mass, up)
    F_body = F if body_com is None else implied_force(body_com, fps, mass, up)
    mag = np.linalg.norm(F_body, axis=1)[1:-1]
    fl = flight[1:-1]
    out = {
        "implied_grf_mean_pct_bw": float(100 * mag[~fl].mean() / bw) if (~fl).any() else float("nan"),
        "implied_grf_max_pct_bw": float(100 * mag.max() / bw),
        "ballistic_pct_bw": float(100 * mag[fl].mean() / bw) if fl.any() else 0.0,
        "flight_frames": int(flight.sum()),
    }
    if body_com is not None:  # the written COM against the joints' own (their gap is the recovery's)
        gap = np.linalg.norm(com - body_com, axis=1)
        out["com_gap_mean_mm"], out["com_gap_max_mm"] = float(1000 * gap.mean()), float(1000 * gap.max())
    if forces is not None and np.any(forces):
        total = forces.sum(axis=1)
        res = np.linalg.norm(total - F, axis=1)[1:-1]
        out["residual_mean_pct_bw"] = float(100 * res.mean() / bw)
        out["residual_max_pct_bw"] = float(100 * res.max() / bw)
        if body_com is not None:  # the same forces against what the joints' own COM needs
            res = np.linalg.norm(total - F_body, axis=1)[1:-1]
            out["joints_residual_mean_pct_bw"] = float(100 * res.mean() / bw)
            out["joints_residual_max_pct_bw"] = float(100 * res.max() / bw)
        fn = forces @ up
        ft = np.linalg.norm(forces - fn[..., None] * up, axis=-1)
        stance = contacts if contacts is not None else np.ones(fn.shape, bool)
        tol = 1e-3 * bw
        if stance.any():
            out["friction_violation_pct"] = float(100 * np.mean(ft[stance] > mu * fn[stance] + tol))
            out["unilateral_violation_pct"] = float(100 * np.mean(fn[stance] < -tol))
        out["swing_force_max_n"] = float(np.abs(forces[~stance]).max()) if (~stance).any() else 0.0
    return out
