"""Zero-lag filtering of motion signals along time (axis 0)."""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, filtfilt


def lowpass(x: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Zero-lag 2nd-order Butterworth along axis 0; returns x unchanged when too short or cutoff >= Nyquist."""
    if cutoff_hz >= 0.5 * fps or len(x) < 13:
        return x
    b, a = butter(2, cutoff_hz / (0.5 * fps))
    return filtfilt(b, a, x, axis=0, padlen=min(len(x) - 1, 3 * max(len(a), len(b))))
