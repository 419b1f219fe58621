"""Cost of the dynamics NLP (build and IPOPT solve) against sequence length.

The kinematic fit of ../shared/data/forceplate/rajagopal_walk.npz (2.4 s, 100 fps) is played forwards
and backwards in turn (continuous at the seams; angular momentum flips sign when played backwards)
to 2x, 4x and 6x its length; prints build and solve seconds and seconds per second of motion.

    python benchmarks/dynamics_scaling.py [--repeats 1 2 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time
from pathlib import Path

import numpy as np

import refine
from refine.contacts.stage import detect_contacts
from refine.dynamics import DynamicsConfig
from refine.dynamics.problem import Problem
from refine.dynamics.reference import Reference

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def there_and_back(ref: Reference, k: int) -> Reference:
    def tile(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a, a[::-1]] * k)

    sign = np.repeat(np.tile([1.0, -1.0], k), ref.n_frames)[:, None]
    return dataclasses.replace(ref, com=tile(ref.com), inertia=tile(ref.inertia), angmom=tile(ref.angmom) * sign,
                               points=tile(ref.points), hips=tile(ref.hips), contacts=tile(ref.contacts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, nargs="+", default=[1, 2, 3], help="forward-backward repeats")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    path = DATA / "forceplate" / "rajagopal_walk.npz"
    motion = refine.load(path)
    fit = refine.fit_kinematics(motion, detect_contacts(motion))
    base = Reference.from_motion(fit.motion, fit.contacts, fit.floor, refine.load_truth(path).mass)
    print("| frames | motion s | build s | solve s | iterations | status | s per s of motion |")
    print("|---|---|---|---|---|---|---|")
    for k in args.repeats:
        ref = there_and_back(base, k)
        t0 = time.perf_counter()
        problem = Problem(ref, DynamicsConfig())
        build = time.perf_counter() - t0
        sol = problem.solve(ref.contacts)
        seconds = ref.n_frames / ref.fps
        print(f"| {ref.n_frames} | {seconds:.1f} | {build:.1f} | {sol.report['seconds']:.1f} | "
              f"{sol.report['iterations']} | {sol.report['status']} | "
              f"{(build + sol.report['seconds']) / seconds:.2f} |", flush=True)


if __name__ == "__main__":
    main()
