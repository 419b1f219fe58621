"""Training labels for the four foot points from measured (foot-level) contact.

Force plates and the clean-mocap rule say whether a *foot* touches the ground. The heel/toe split
is kinematic: within foot contact, a point is in contact while it is within ``tol_m`` of its own
rest height r_p (10th percentile of its height above the floor over its foot's contact frames);
if neither point qualifies in a contact frame, the one closer to its rest height is in contact, so
that foot contact = heel or toe exactly. ``tol_m`` is 1.5 cm: the later stages hold a labelled point
still on the floor, so a heel that is rising or a toe that is still coming down must not carry the label.
"""

from __future__ import annotations

import numpy as np

from ..floor import Floor, estimate_floor
from ..motion import Motion
from ..signal import lowpass
from ..skeletons import CONTACT_POINTS
from .rule import rule_contacts

# The clean-mocap rule's thresholds, calibrated against force plates (the 8 trials of forceplate/, clean joints,
# at their own rate): mean foot-level F1 0.978 (running 0.98), median |onset/offset error| 0 frames, 87 % within
# 1 frame. The rule the mocap_clean files carry (5 cm, 0.3 m/s) scores 0.897 (running 0.55: it halves the stances
# of a run); a fixed 1 m/s limit scored 0.971 but put running touch-downs 2 frames late (60 fps), because a foot
# that lands at running speed is still decelerating on the floor: hence the limit that grows with body speed.
RULE_MAX_HEIGHT_M = 0.04
RULE_MAX_SPEED_MPS = 1.0
RULE_SPEED_PER_BODY_SPEED = 0.7
RULE_CUTOFF_HZ = 6.0


def rule_feet(motion: Motion) -> np.ndarray:
    """Foot labels (T, 2) [left, right] of clean mocap (+Z up): the heuristic rule of :mod:`refine.contacts.rule`
    with the calibrated thresholds (speed limit max(1 m/s, 0.7 x pelvis speed)), its floor level at the clip's
    lowest foot heights (2nd percentile, on the rule's low-passed positions); a foot touches the floor while its
    heel or toe does."""
    z = np.percentile(lowpass(motion.select(CONTACT_POINTS), motion.fps, RULE_CUTOFF_HZ)[..., 2], 2)
    floor = Floor(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, z]), "2nd percentile of the foot heights")
    down = rule_contacts(motion, floor, RULE_MAX_HEIGHT_M, RULE_MAX_SPEED_MPS, RULE_CUTOFF_HZ,
                         RULE_SPEED_PER_BODY_SPEED).labels
    return np.stack([down[:, 0] | down[:, 1], down[:, 2] | down[:, 3]], axis=1)


def split_heel_toe(motion: Motion, feet: np.ndarray, tol_m: float = 0.015) -> np.ndarray:
    """Point labels (T, 4) from foot labels (T, 2) [left, right] on a clean motion."""
    floor = estimate_floor(motion, np.repeat(feet, 2, axis=1))
    h = floor.height(motion.select(CONTACT_POINTS))  # (T, 4)
    labels = np.zeros(h.shape, dtype=bool)
    for foot in range(2):
        on = feet[:, foot]
        if not on.any():
            continue
        cols = [2 * foot, 2 * foot + 1]
        excess = h[:, cols] - np.percentile(h[on][:, cols], 10, axis=0)
        pts = (excess < tol_m) & on[:, None]
        lonely = on & ~pts.any(axis=1)
        pts[lonely, np.argmin(excess[lonely], axis=1)] = True
        labels[:, cols] = pts
    return labels


def truth_feet(contact: np.ndarray, valid: np.ndarray | None, kinematic: np.ndarray | None) -> np.ndarray:
    """Foot labels: measured contact where valid, the kinematic label elsewhere (e.g. off the plates)."""
    if valid is None or kinematic is None:
        return contact.astype(bool)
    return np.where(valid, contact, kinematic).astype(bool)
