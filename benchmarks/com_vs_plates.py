"""How far each stage's COM lies from the force plates' own (the evidence behind the full-body recovery's pull).

The plates' COM: the total measured force integrated twice, c'' = F / m + g, with a quadratic drift (the two
integration constants and a constant force bias) fitted away against the COM compared. Over the longest run of
frames where the plates see every foot, per file of ../shared/data/forceplate (clean joints in), the RMS
distance in mm of the kinematic fit's COM (the body model on the fitted joints), of the optimized COM the
dynamics stage writes, and of the final joints' own COM.

    python benchmarks/com_vs_plates.py [--only NAME]
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import refine
from refine.metrics.accuracy import similarity
from refine.pipeline import joints_com

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
GRAVITY = np.array([0.0, 0.0, -9.81])


def plate_com(grf_total: np.ndarray, mass: float, fps: float) -> np.ndarray:
    """The plates' COM up to a quadratic (T, 3): the total force integrated twice by the trapezoid rule."""
    a = grf_total / mass + GRAVITY
    v = np.concatenate([[np.zeros(3)], np.cumsum((a[1:] + a[:-1]) / 2, axis=0) / fps])
    return np.concatenate([[np.zeros(3)], np.cumsum((v[1:] + v[:-1]) / 2, axis=0) / fps])


def rms_off(com: np.ndarray, plates: np.ndarray, fps: float) -> float:
    """RMS distance, mm, of ``com`` from ``plates`` once a quadratic in time per axis is fitted away."""
    t = np.arange(len(com)) / fps
    basis = np.stack([np.ones_like(t), t, t**2], axis=1)
    res = com - plates
    res -= basis @ np.linalg.lstsq(basis, res, rcond=None)[0]
    return float(1000 * np.sqrt((res**2).sum(axis=1).mean()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", help="substring of the file names to run")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    print("| file | frames | kinematic COM | written COM (dynamics) | final joints' COM |")
    print("|---|---|---|---|---|")
    for path in sorted((DATA / "forceplate").glob("*.npz")):
        if args.only and args.only not in path.stem:
            continue
        z = np.load(path, allow_pickle=True)
        result = refine.run(refine.load(path), truth=refine.load_truth(path))
        if result.failed:
            print(f"| {path.stem} | FAILED: {result.failed.message} |")
            continue
        kin, dyn = (next(o for o in result.outputs if o.name == n) for n in ("kinematics", "dynamics"))
        joints = dyn.motion.joints
        final = joints_com(dyn)
        measured = np.isfinite(z["joints"]).all(axis=(0, 2))
        _, R, shift = similarity(joints[:, measured].reshape(-1, 3), z["joints"][:, measured].reshape(-1, 3))
        valid = np.flatnonzero(z["grf_total_valid"].astype(bool))
        runs = np.split(valid, np.flatnonzero(np.diff(valid) > 1) + 1)
        span = max(runs, key=len)
        fps = float(z["fps"])
        plates = plate_com(z["grf_total"][span], float(z["mass"]), fps)
        cells = [rms_off((c @ R.T + shift)[span], plates, fps) for c in (kin.com, dyn.com, final)]
        print(f"| {path.stem} | {len(span)} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
