"""Jumps the pose alone shows: flight that no stance could make.

While a foot point stands on the floor, the body's COM height above the lowest foot point,

    H(t) = c_z(t) - min_p z_p(t),

is the COM's own height over the floor, and a floor pushes but cannot pull: H'' >= -g. Root-relative input
has no path, yet a jump's take-off shows in H: the push-off drives H' up to the take-off speed, then the feet
leave with the body and H' falls to ~0 within a few frames, a deceleration far beyond g that no stance makes.
The landing shows the same kink (H' from ~0 to the speed of the fall). Between a take-off kink t0 and a
landing kink t1 the COM flies the parabola through H(t0) and H(t1), whose take-off speed

    v0 = (H(t1) - H(t0)) / tau + g tau / 2,    tau = t1 - t0,

must match the speed H' showed just before t0 (within ``speed_tolerance``) and lift the body at least
``min_rise`` leg lengths above H (a jump, not a running stride: a run's ~1-3 cm rise is below what an
estimate's noise lets one see). Frames where that parabola runs more than ``edge`` leg lengths above H are
flight: every foot point's contact score there falls by ``penalty``.

A kink must show both in H and in the lowest point's own COM height c_z - z_p (where the lowest point
changes, heel to toe, the minimum alone bends), and the take-off must come out of a stance the learned model
decoded (so the kink of a foot landing after a flight the model saw is not read as a take-off).

On forceplate_noisy this fires on the drop jump only (its 0.4 s flight after the rebound; the step off the box
has no push and no kink) and nowhere on the walks, runs and squats; see :class:`BallisticPrior`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import minimum_filter1d

from ..body.pose import body_and_com
from ..motion import Motion
from ..signal import lowpass
from ..skeletons import CONTACT_POINTS
from .features import GRAVITY, FeatureConfig, leg_length

log = logging.getLogger(__name__)
CUTOFF_HZ = FeatureConfig.cutoff_hz  # smoothed as the contact features are


@dataclass(frozen=True)
class Jump:
    """One flight found: the kinks (take-off t0, landing t1, frames), the flight frames [first, last], the
    parabola's take-off speed v0 (m/s) and its highest point above H (leg lengths)."""

    t0: int
    t1: int
    first: int
    last: int
    v0: float
    rise: float


@dataclass(frozen=True)
class BallisticPrior:
    """Flights of jumps found from the COM over the feet (module docstring); ``enabled`` False: off.

    kink_g: how much faster than g H must decelerate at a kink (in g; 2: twice gravity);
    min_stance_s: the decoded stance the take-off comes out of; min_flight_s: the shortest flight looked for;
    window_s: how far the kink and the speed before it are looked for; speed_tolerance: relative mismatch
    allowed between the parabola's v0 and the speed seen;
    min_rise, edge: leg lengths (see module docstring); penalty: score units off every point's contact score.

    On forceplate_noisy (leave-one-trial-out models) the drop jump's root-relative file 0.742 -> 0.909
    foot-level F1, its world and cam files 0.903 -> 0.986 and 0.915 -> 0.980; the other 21 files unchanged
    (no jump found). With the shipped model, a 0.1 leg-length rise also fired on a run (root-relative 0.924 ->
    0.911) and, with a 1.5 g kink, on a squat's fast rise (world 0.999 -> 0.990); 1.5 g at 0.15 leg lengths
    found the same jumps as 2 g. The rate matters through the 8 Hz smoothing: on the synthetic jump of the tests
    (the floor's push falls to nothing at take-off) a 0.41 s flight is found from 30 fps up, a 0.35 s one from
    50 fps, and at 25 fps only a 0.5 s one."""

    enabled: bool = True
    kink_g: float = 2.0
    min_stance_s: float = 0.1
    min_flight_s: float = 0.06
    window_s: float = 0.1
    speed_tolerance: float = 0.3
    min_rise: float = 0.15
    edge: float = 0.015
    penalty: float = 30.0

    def jumps(self, motion: Motion, labels: np.ndarray, com: np.ndarray | None = None) -> list[Jump]:
        """The jumps in ``motion`` given first-pass contact ``labels`` (T, 4); ``com`` (T, 3): the body model's COM
        of its joints where the caller has it (built here otherwise)."""
        if not self.enabled or motion.n_frames < 5:
            return []
        fps, T = motion.fps, motion.n_frames
        if com is None:
            _, com = body_and_com(motion.joints, motion.joint_names, mass=1.0)
        c_z = lowpass(com, fps, CUTOFF_HZ)[:, 2]
        feet = lowpass(motion.select(CONTACT_POINTS), fps, CUTOFF_HZ)[..., 2]
        lowest = np.argmin(feet, axis=1)
        H = c_z - feet[np.arange(T), lowest]
        v = np.gradient(H) * fps
        a_own = np.gradient(np.gradient(c_z[:, None] - feet, axis=0), axis=0)[np.arange(T), lowest] * fps**2
        near = max(1, round(0.03 * fps))
        a = np.maximum(np.gradient(v) * fps, minimum_filter1d(a_own, 2 * near + 1))  # both must bend
        kink = -self.kink_g * GRAVITY
        L = leg_length(motion)
        stance = labels.any(axis=1)
        w, min_stance = max(1, round(self.window_s * fps)), round(self.min_stance_s * fps)
        min_flight = max(2, round(self.min_flight_s * fps))
        found, run, t = [], 0, 1
        while t < T - 1:
            run = run + 1 if stance[t] else 0
            if run < min_stance or a[t] >= kink:
                t += 1
                continue
            end = t
            while end + 1 < min(T, t + w + 1) and stance[end + 1]:
                end += 1
            t0 = t + int(np.argmin(a[t:end + 1]))
            jump = self._landing(H, v, a, t0, w, min_flight, kink, L, fps)
            if jump is None:
                t += 1
                continue
            found.append(jump)
            t, run = jump.t1, 0
        return found

    def _landing(self, H: np.ndarray, v: np.ndarray, a: np.ndarray, t0: int, w: int, min_flight: int, kink: float,
                 L: float, fps: float) -> Jump | None:
        """The landing kink whose parabola from t0 best matches the take-off speed, if it makes a jump."""
        T = len(H)
        v_seen = float(np.max(v[max(t0 - w, 0):t0 + 1]))
        if v_seen <= 0:
            return None
        best = None
        for t1 in range(t0 + min_flight, min(T - 2, t0 + round(3 * v_seen / GRAVITY * fps)) + 1):  # a[t1 + 1] exists
            if a[t1] >= kink or a[t1] > a[t1 - 1] or a[t1] > a[t1 + 1]:
                continue
            tau = (t1 - t0) / fps
            v0 = (H[t1] - H[t0]) / tau + GRAVITY * tau / 2
            miss = abs(v0 - v_seen) / v_seen
            if miss <= self.speed_tolerance and (best is None or miss < best[0]):
                best = (miss, t1, v0)
        if best is None:
            return None
        _, t1, v0 = best
        tau = np.arange(t1 - t0 + 1) / fps
        above = (H[t0] + v0 * tau - GRAVITY / 2 * tau**2 - H[t0:t1 + 1]) / L
        if above.max() < self.min_rise or v0**2 / (2 * GRAVITY) / L < self.min_rise:
            return None
        flight = np.flatnonzero(above > self.edge) + t0
        return Jump(t0, t1, int(flight[0]), int(flight[-1]), float(v0), float(above.max()))

    def offsets(self, motion: Motion, labels: np.ndarray, com: np.ndarray | None = None) -> np.ndarray:
        """(T, 4) to add to the contact scores: -penalty on the flight frames of every jump found, else 0."""
        out = np.zeros((motion.n_frames, len(CONTACT_POINTS)))
        for jump in self.jumps(motion, labels, com):
            out[jump.first:jump.last + 1] = -self.penalty
            log.info("jump found: flight %.2f-%.2f s (take-off at %.1f m/s, %.2f leg lengths up): its contact labels "
                     "are decoded again without stance there", jump.first / motion.fps, (jump.last + 1) / motion.fps,
                     jump.v0, jump.rise)
        return out
