"""Forces and physical validity of the dynamics stage against force plates (issue 5 acceptance).

Runs the full pipeline (contacts, kinematics, dynamics) on ../shared/data/forceplate (clean joints)
and ../shared/data/forceplate_noisy (all frames) and prints one row per file: per-foot vertical GRF
RMSE (% body weight, each side by its own body weight) and correlation, total vertical GRF RMSE,
the dynamics residual, ballistic force of the final joints, max implied GRF, the gap between the written
COM and the final joints' own (mean / max, mm), W-MPJPE after kinematics and after dynamics and their
ratio, and seconds of compute per second of motion per stage.

    python benchmarks/dynamics_forces.py [--clean] [--noisy] [--only NAME]
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import refine

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
COLUMNS = ("file", "L rmse", "R rmse", "L r", "R r", "total rmse", "resid %", "ballistic %", "max GRF %",
           "COM gap mm", "W-MPJPE kin->dyn", "ratio", "kin s/s", "dyn s/s")


def row(path: Path, truth_path: Path) -> list[str]:
    motion = refine.load(path)
    truth = refine.load_truth(truth_path)
    result = refine.run(motion, truth=truth)
    if result.failed:
        return [path.stem, f"FAILED: {result.failed.message}"]
    k, d = result.metrics["kinematics"], result.metrics["dynamics"]
    sec = {r.name: r.seconds / motion.duration for r in result.reports}
    key = "w_mpjpe_sim_mm" if motion.root_relative else "w_mpjpe_mm"
    return [path.stem, f"{d['vgrf_left_rmse_pct_bw']:.1f}", f"{d['vgrf_right_rmse_pct_bw']:.1f}",
            f"{d['vgrf_left_r']:.3f}", f"{d['vgrf_right_r']:.3f}", f"{d['vgrf_total_rmse_pct_bw']:.1f}",
            f"{d['residual_mean_pct_bw']:.3f}", f"{d['ballistic_pct_bw']:.1f}", f"{d['implied_grf_max_pct_bw']:.0f}",
            f"{d['com_gap_mean_mm']:.1f} / {d['com_gap_max_mm']:.1f}", f"{k[key]:.1f} -> {d[key]:.1f}",
            f"{d[key] / k[key]:.3f}", f"{sec['kinematics']:.2f}", f"{sec['dynamics']:.2f}"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clean", action="store_true", help="only the clean forceplate/ joints")
    ap.add_argument("--noisy", action="store_true", help="only forceplate_noisy/")
    ap.add_argument("--only", help="substring of the file names to run")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    both = not (args.clean or args.noisy)
    jobs = []
    if args.clean or both:
        jobs += [(p, p) for p in sorted((DATA / "forceplate").glob("*.npz"))]
    if args.noisy or both:
        jobs += [(p, DATA / "forceplate" / (p.stem.split("__")[0] + ".npz"))
                 for p in sorted((DATA / "forceplate_noisy").glob("*.npz"))]
    print("| " + " | ".join(COLUMNS) + " |")
    print("|" + "---|" * len(COLUMNS))
    for path, truth in jobs:
        if args.only and args.only not in path.stem:
            continue
        print("| " + " | ".join(row(path, truth)) + " |", flush=True)


if __name__ == "__main__":
    main()
