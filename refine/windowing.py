"""Overlapping windows over a long sequence (the kinematic fit and the trajectory optimization both use them).

Windows of W frames start at s_0 = 0 < s_1 < ... with s_k+1 = s_k + W - O (O the overlap), the last one
ending at T. Window k+1 holds its first ``SEAM_FRAMES`` frames at window k's solution (second differences
span three frames, so two held frames carry one motion across the seam), and the stitched result keeps
window k's frames [s_k, s_k+1): the overlap keeps window k's end conditions away from the frames it hands
over, so cost is linear in T and memory bounded by one window.
"""

from __future__ import annotations

SEAM_FRAMES = 2


def window_starts(n_frames: int, window: int, overlap: int) -> list[int]:
    """Start frames of windows of ``window`` frames covering ``n_frames`` (one window if it fits)."""
    if n_frames <= window:
        return [0]
    step = max(window - overlap, SEAM_FRAMES + 1)
    return list(range(0, n_frames - window, step)) + [n_frames - window]


def layout(n_frames: int, fps: float, window_s: float, overlap_s: float) -> tuple[int, list[int]]:
    """The window length W in frames and the windows' starts: as many windows as ``window_s`` needs, each
    shortened to the least length that still covers ``n_frames`` with the overlap, so no window solves
    frames twice beyond it (13.5 s in 10 s windows: two of 7.25 s, not two of 10 s)."""
    window = min(n_frames, max(round(window_s * fps), 4 * SEAM_FRAMES))
    overlap = round(overlap_s * fps)
    k = len(window_starts(n_frames, window, overlap))
    if k > 1:
        window = max(-(-(n_frames + (k - 1) * overlap) // k), overlap + SEAM_FRAMES + 1, 4 * SEAM_FRAMES)
    return window, window_starts(n_frames, window, overlap)
