"""Rule-based contact labels: a foot point touches the floor when it is low and slow.

point in contact  <=>  height above floor < ``max_height`` and horizontal speed < ``max_speed``,
with speed from positions low-pass filtered at ``cutoff_hz`` (zero-lag Butterworth), so that
estimator noise does not read as motion (Starke et al. 2020, appendix A.3, with a filter).
With ``speed_per_body_speed`` k > 0 the speed limit is max(``max_speed``, k |v_pelvis|) per frame
(horizontal pelvis speed low-passed at 2 Hz): a foot that lands at running speed is still decelerating
when it touches down, and a swing foot moves at about twice the body's speed.
This is the heuristic baseline, not the learned classifier.
"""

from __future__ import annotations

import numpy as np

from ..floor import Floor
from ..motion import Motion
from ..signal import lowpass
from ..skeletons import CONTACT_POINTS
from .schedule import ContactSchedule


def rule_contacts(motion: Motion, floor: Floor, max_height: float = 0.05, max_speed: float = 0.3,
                  cutoff_hz: float = 6.0, speed_per_body_speed: float = 0.0) -> ContactSchedule:
    pts = lowpass(motion.select(CONTACT_POINTS), motion.fps, cutoff_hz)
    h = floor.height(pts)
    speed = floor.speed_along(pts, motion.fps)
    limit = np.full((len(pts), 1), max_speed)
    what = f"speed < {max_speed} m/s"
    if speed_per_body_speed > 0:
        body = floor.speed_along(lowpass(motion["pelvis"], motion.fps, 2.0), motion.fps)
        limit = np.maximum(limit, speed_per_body_speed * body[:, None])
        what = f"speed < max({max_speed} m/s, {speed_per_body_speed} x pelvis speed)"
    labels = (h < max_height) & (speed < limit)
    return ContactSchedule(labels, None, f"rule (height < {max_height} m, {what})")
