"""Window layout of long inputs (kinematic fit and trajectory optimization)."""

from __future__ import annotations

from itertools import pairwise

import pytest

from refine.windowing import SEAM_FRAMES, layout


@pytest.mark.parametrize("n_frames", [1001, 1350, 3000, 12000, 12345])
def test_windows_cover_the_sequence_with_the_overlap_and_solve_no_frame_more_than_needed(n_frames):
    fps, window_s, overlap_s = 100.0, 10.0, 1.0
    longest, overlap = round(window_s * fps), round(overlap_s * fps)
    window, starts = layout(n_frames, fps, window_s, overlap_s)
    assert longest >= window and starts[0] == 0 and starts[-1] + window == n_frames
    assert all(window - overlap >= b - a > SEAM_FRAMES for a, b in pairwise(starts))  # each seam overlaps >= O
    k = len(starts)
    assert k == -(-(n_frames - overlap) // (longest - overlap))  # as many windows as 10 s ones need
    assert k * window - n_frames < (k - 1) * overlap + k  # frames solved twice: the overlaps, up to rounding


def test_a_sequence_that_fits_is_one_window():
    assert layout(1000, 100.0, 10.0, 1.0) == (1000, [0])
