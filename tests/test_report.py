"""report.html: self-contained (no network), the figures present and drawn, the metrics table kept."""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest
from conftest import SAMPLES

from refine import plots
from refine.config import RunConfig
from refine.io import load
from refine.metrics import load_truth
from refine.pipeline import run
from refine.report import METRICS, frame_errors, metrics_document, report_html
from refine.save import save

FIGURES = ("Vertical ground reaction force per foot", "Foot height above the floor", "Skate speed of planted feet",
           "Centre of mass height and path", "Contact timeline", "Joint position error against the truth")
CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome",
                                                "google-chrome-stable", "chrome", "headless_shell")) if p), None)


@pytest.fixture(scope="module")
def walk():
    """The sample walk (gait2354 with monocular-like noise) through every stage, with its force-plate truth."""
    truth = load_truth(SAMPLES / "walk_truth.npz")
    result = run(load(SAMPLES / "walk_noisy_world.npz"), truth=truth)
    assert result.final.name == "dynamics"
    return result


@pytest.fixture(scope="module")
def page(walk) -> str:
    return report_html(metrics_document(walk), walk)


def _titles(html: str) -> list[str]:
    return re.findall(r"<svg\b[^>]*><title>([^<]*)</title>", html)


def test_report_has_every_figure_as_inline_svg(page):
    assert _titles(page) == list(FIGURES)
    assert page.count("<svg") == page.count("</svg>") == len(FIGURES)
    for title in FIGURES:
        assert f'aria-label="{title}"' in page
    assert "force plates" in page  # the truth's GRF is overlaid
    assert "<figcaption>" in page


def test_report_makes_no_network_reference(page):
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:|//)""", page, re.I)
    assert "@import" not in page and "<script" not in page and "<link" not in page
    assert "http" not in page  # not even an XML namespace URI


def test_report_keeps_the_table_statuses_and_options(walk, page):
    doc = metrics_document(walk)
    assert page.count('class="best"') >= 5
    for key in ("w_mpjpe_mm", "vgrf_total_rmse_pct_bw", "skate_pct"):
        assert METRICS[key][0] in page
    solver = doc["stages"]["dynamics"]["solver"]
    assert f"{solver['status']}, {solver['iterations']} iterations" in page
    assert "kinematics.sigma_data_m" in page and "dynamics.mu" in page  # the options used
    assert str(SAMPLES / "walk_noisy_world.npz") in page
    assert "Thresholds: penetration 2 cm below the floor, float 3 cm above the support, skate 0.1 m/s" in page
    assert "{&#x27;penetration_m" not in page  # in words, not as a dict (the options table lists the fields)
    assert "<td>the file&#x27;s joint names</td>" in page


def test_results_print_as_one_readable_line_not_their_arrays(walk):
    """In a notebook a Result, a stage's output, a Motion and a contact schedule show what they are (a Result's
    default dataclass repr was 50 kB of arrays)."""
    for obj, needle in ((walk, "dynamics ok; final: dynamics"), (walk.final, "dynamics: Motion(151 frames"),
                        (walk.input, "151 frames at 60 fps (2.52 s), 19 joints, with its path"),
                        (walk.final.contacts, "151 frames in contact: l_heel")):
        text = repr(obj)
        assert needle in text and len(text) < 400 and "array(" not in text, text


def test_frame_errors_are_the_terms_of_w_mpjpe(walk):
    for out in walk.outputs:
        err = frame_errors(out.motion, walk.truth)
        assert err.shape == (out.motion.n_frames,) and np.isfinite(err).all()
        assert np.mean(err) == pytest.approx(walk.metrics[out.name]["w_mpjpe_mm"], rel=1e-9)


def test_report_shows_where_the_refinement_helped(walk):
    """What the figures draw for this walk: lower joint error in most frames, and a total vertical force
    that follows the force plates, where the input's centre of mass implies forces far off them; along the floor
    the dynamics' forces follow the plates far closer than the kinematic fit's centre of mass implies."""
    before, after = (frame_errors(o.motion, walk.truth) for o in (walk.outputs[0], walk.final))
    assert np.mean(after < before) > 0.8
    m = walk.metrics
    assert m["dynamics"]["vgrf_total_rmse_pct_bw"] < 0.2 * m["input"]["vgrf_total_rmse_pct_bw"]
    assert m["dynamics"]["hgrf_total_rmse_pct_bw"] < 0.3 * m["kinematics"]["hgrf_total_rmse_pct_bw"]


def test_report_without_truth_has_no_truth_figure(tmp_path):
    result = run(load(SAMPLES / "walk_noisy_world.npz"), truth=None)
    paths = save(result, tmp_path)
    page = paths["report.html"].read_text()
    assert _titles(page) == list(FIGURES[:-1])
    assert "force plates" not in page


def test_plots_mark_nan_gaps_and_return_titled_svg():
    t = np.arange(50) / 50
    stance = np.zeros((50, 2), bool)
    stance[10:30] = True
    svg = plots.grf_plot(t, stance, total_before=np.full(50, np.nan), total_after=np.ones(50))
    assert svg.startswith("<svg") and "<title>Vertical ground reaction force per foot</title>" in svg
    assert "left foot" not in svg  # no per-foot data: only the total row


def test_long_series_are_drawn_with_their_peaks_and_gaps_in_a_bounded_figure():
    """10 minutes at 100 fps: each series is drawn from at most MAX_POINTS samples, its spike and its NaN gap
    kept; the stance shading is one rectangle per stance. The GRF figure of such an input was 717 kB for one path
    at 2 minutes before."""
    n = 60_000
    t = np.arange(n) / 100.0
    y = np.sin(t)
    y[31_337] = 5.0  # a one-frame spike
    y[40_000:40_500] = np.nan  # a 5 s gap
    x, yd = plots._decimated(t, y)
    assert len(x) <= plots.MAX_POINTS and np.all(np.diff(x) > 0)
    assert np.nanmax(yd) == 5.0 and x[np.nanargmax(yd)] == t[31_337]
    assert np.isnan(yd[(x > 401) & (x < 404)]).all() and np.isfinite(yd[x < 399]).all()
    stance = np.stack([(t % 1.0) < 0.6, (t % 1.0) > 0.5], axis=1)
    svg = plots.grf_plot(t, stance, after=np.stack([y, y], axis=1), total_after=y)
    assert len(svg) < 600_000, len(svg)


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium / chrome binary on PATH")
def test_report_renders_in_headless_chromium(walk, tmp_path):
    paths = save(walk, tmp_path / "out")
    shot = tmp_path / "page.png"
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    f"--screenshot={shot}", "--window-size=1100,4000", paths["report.html"].as_uri()],
                   check=True, capture_output=True, timeout=120)
    image = cv2.imread(str(shot))[:, :, ::-1].astype(int)  # RGB
    assert image.shape[:2] == (4000, 1100)

    def share(hex_color: str) -> float:
        rgb = np.array([int(hex_color[i:i + 2], 16) for i in (1, 3, 5)])
        return float(np.mean(np.abs(image - rgb).sum(axis=2) < 60))

    # The figures were drawn: curves in the input's and the final stage's colours cover visible areas.
    assert share(plots.BEFORE) > 0.001 and share(plots.AFTER) > 0.001


def test_report_says_whether_keypoints_or_the_inputs_own_bearings_were_matched(page):
    """The world-frame sample has neither; the camera-frame sample is held to its bearings from the camera."""
    assert "Image keypoints</th><td>not used (none)" in page
    config = dataclasses.replace(RunConfig(), stages=("contacts", "kinematics"))
    cam = run(load(SAMPLES / "walk_noisy_cam.npz"), config)
    assert "the camera-frame input&#x27;s own bearings are held" in report_html(metrics_document(cam), cam)
