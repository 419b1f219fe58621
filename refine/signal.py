"""Signals along time (axis 0): zero-lag filtering and finite differences."""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, filtfilt


def lowpass(x: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Zero-lag 2nd-order Butterworth along axis 0; returns x unchanged when too short or cutoff >= Nyquist."""
    if cutoff_hz >= 0.5 * fps or len(x) < 13:
        return x
    b, a = butter(2, cutoff_hz / (0.5 * fps))
    return filtfilt(b, a, x, axis=0, padlen=min(len(x) - 1, 3 * max(len(a), len(b))))


def com_acceleration(com: np.ndarray, fps: float) -> np.ndarray:
    """Second central difference c'' (T, 3); the two end frames copy their neighbours."""
    acc = np.empty_like(com)
    acc[1:-1] = (com[2:] - 2 * com[1:-1] + com[:-2]) * fps**2
    acc[0], acc[-1] = acc[1], acc[-2]
    return acc
