"""Rule-based contact labels: a foot point touches the floor when it is low and slow.

point in contact  <=>  height above floor < ``max_height`` and horizontal speed < ``max_speed``,
with speed from positions low-pass filtered at ``cutoff_hz`` (zero-lag Butterworth), so that
estimator noise does not read as motion (Starke et al. 2020, appendix A.3, with a filter).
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
                  cutoff_hz: float = 6.0) -> ContactSchedule:
    pts = lowpass(motion.select(CONTACT_POINTS), motion.fps, cutoff_hz)
    h = floor.height(pts)
    v = np.gradient(pts, axis=0) * motion.fps
    v_h = v - (v @ floor.normal)[..., None] * floor.normal
    speed = np.linalg.norm(v_h, axis=-1)
    labels = (h < max_height) & (speed < max_speed)
    return ContactSchedule(labels, None, f"rule (height < {max_height} m, speed < {max_speed} m/s)")
