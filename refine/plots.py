"""Report figures: functions that take arrays and return inline SVG (matplotlib, no pyplot, no GUI).

One colour code throughout: the input ("before") in orange, the final stage ("after") in blue, the
ground truth in black, contact phases shaded grey. Every figure starts with a ``<title>`` naming it.
Time series share the x axis in seconds, so a bad stretch reads across figures.
"""

from __future__ import annotations

import functools
import html
import io
import re
from collections.abc import Callable, Sequence
from typing import ParamSpec

import numpy as np
from matplotlib import rc_context
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure

BEFORE, AFTER, TRUTH, STANCE = "#e66101", "#2166ac", "black", "#dddddd"
WIDTH_IN, ROW_IN = 9.0, 1.7
LEGEND_ORDER = ("input", "final", "force plates")
SPEED_FLOOR_MPS = 1e-3  # log-scale floor of the skate plot
MAX_POINTS = 2000  # per drawn series: about twice the figure's width in pixels (a 10-minute input has 60 000 frames)
_RC = {"svg.fonttype": "none", "font.size": 9, "axes.spines.top": False, "axes.spines.right": False,
       "legend.frameon": False, "legend.fontsize": 8}
# The XML prolog, DOCTYPE, metadata and namespace declarations: an inline <svg> in HTML needs none of them
# (the HTML parser supplies the namespaces), and dropping them keeps every URI out of the page.
P = ParamSpec("P")
_SVG_CLUTTER = re.compile(r'^.*?(?=<svg)|<metadata>.*?</metadata>|\s+xmlns(:\w+)?="[^"]*"', re.S)


def to_svg(fig: Figure, title: str) -> str:
    """Inline SVG of ``fig`` with ``title`` as its first child (deterministic ids, text kept as text)."""
    buf = io.StringIO()
    with rc_context({"svg.hashsalt": title}):
        fig.savefig(buf, format="svg", bbox_inches="tight")
    svg = _SVG_CLUTTER.sub("", buf.getvalue())
    label = html.escape(title)
    return re.sub(r"<svg\b([^>]*)>", rf'<svg\1 role="img" aria-label="{label}"><title>{label}</title>', svg, count=1)


def _styled(plot: Callable[P, str]) -> Callable[P, str]:
    """Run a plot function under the report's matplotlib style (read when artists are made and saved)."""
    @functools.wraps(plot)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> str:
        with rc_context(_RC):
            return plot(*args, **kwargs)
    return wrapper


def _figure(rows: int, cols: int = 1, height: float | None = None, **kw) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(WIDTH_IN, height or ROW_IN * rows + 0.4), layout="constrained")
    return fig, fig.subplots(rows, cols, squeeze=False, **kw)


def _shade(ax: Axes, time: np.ndarray, mask: np.ndarray, label: str | None = None) -> None:
    """Grey background where ``mask`` (T,) is true, each run of frames one rectangle (:func:`_spans`)."""
    for k, (x0, width) in enumerate(_spans(time, mask)):
        ax.axvspan(x0, x0 + width, color=STANCE, lw=0, label=None if k else label)


def _decimated(x: np.ndarray, y: np.ndarray, limit: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) with at most ``limit`` samples: in buckets of consecutive samples, each bucket's lowest and highest
    in time order (peaks and dips stay where they are drawn), an all-NaN bucket as one NaN (a gap stays a gap)."""
    n = len(x)
    if n <= limit:
        return x, y
    size = -(-2 * n // limit)  # samples per bucket, two kept from each
    keep = []
    for start in range(0, n, size):
        part = y[start:start + size]
        if np.isnan(part).all():
            keep.append(start)
        else:
            keep += sorted({start + int(np.nanargmin(part)), start + int(np.nanargmax(part))})
    return x[keep], y[keep]


def _legend(fig: Figure) -> None:
    """One legend above the axes for the labels of all of them (keeps the data uncovered)."""
    handles: dict[str, Artist] = {}
    for ax in fig.axes:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, h)
    order = sorted(handles, key=lambda label: LEGEND_ORDER.index(label) if label in LEGEND_ORDER else len(handles))
    fig.legend([handles[k] for k in order], order, loc="outside upper right", ncols=len(order))


def _plot(ax: Axes, time: np.ndarray, y: np.ndarray | None, color: str, label: str, **kw) -> None:
    if y is not None:
        ax.plot(*_decimated(time, np.asarray(y, float)), color=color, lw=1.6 if color == AFTER else 1.2, label=label,
                **kw)


@_styled
def grf_plot(time: np.ndarray, stance: np.ndarray, after: np.ndarray | None = None,
             truth: np.ndarray | None = None, total_before: np.ndarray | None = None,
             total_after: np.ndarray | None = None, truth_total: np.ndarray | None = None) -> str:
    """Vertical GRF in body weights: left foot, right foot (rows shown when ``after`` or ``truth``
    (T, 2) exist) and the total, with the final stage's stance (T, 2) shaded.

    ``total_before``/``total_after`` (T,) are the totals the input's and the final centre of mass
    imply, m (c'' - g) . n / (m g); ``truth_total`` the force plates' sum. NaN samples are gaps.
    """
    feet = after is not None or truth is not None
    fig, axes = _figure(3 if feet else 1, sharex=True)
    panels = ([("left foot", 0), ("right foot", 1)] if feet else []) + [("total, from the COM", None)]
    for ax, (name, k) in zip(axes[:, 0], panels, strict=True):
        _shade(ax, time, stance[:, k] if k is not None else stance.any(axis=1), "stance (final)")
        if k is None:
            _plot(ax, time, total_before, BEFORE, "input")
            _plot(ax, time, total_after, AFTER, "final")
            _plot(ax, time, truth_total, TRUTH, "force plates", ls="--")
        else:
            _plot(ax, time, None if after is None else after[:, k], AFTER, "final")
            _plot(ax, time, None if truth is None else truth[:, k], TRUTH, "force plates", ls="--")
        ax.set_ylabel(f"{name}\nbody weights")
        ax.axhline(0, color="0.5", lw=0.6)
    if total_before is not None:  # the input's implied force can spike far beyond the plausible range
        shown = np.concatenate([y for y in (total_after, truth_total) if y is not None] or [np.zeros(1)])
        axes[-1, 0].set_ylim(-1.0, max(3.0, float(np.max(shown, where=np.isfinite(shown), initial=0))) + 0.5)
    axes[-1, 0].set_xlabel("time (s)")
    _legend(fig)
    return to_svg(fig, "Vertical ground reaction force per foot")


@_styled
def foot_height_plot(time: np.ndarray, before: np.ndarray, after: np.ndarray, stance: np.ndarray,
                     float_m: float, penetration_m: float) -> str:
    """Height above the floor of each foot's lowest contact point (T, 2) [left, right], input
    (its own floor) and final (the final floor), with the float and penetration limits dotted."""
    fig, axes = _figure(2, sharex=True)
    for k, ax in enumerate(axes[:, 0]):
        _shade(ax, time, stance[:, k], "stance (final)")
        _plot(ax, time, 100 * before[:, k], BEFORE, "input")
        _plot(ax, time, 100 * after[:, k], AFTER, "final")
        ax.axhline(0, color="0.3", lw=0.8)
        for limit, name in ((float_m, "float"), (-penetration_m, "penetration")):
            ax.axhline(100 * limit, color="0.3", lw=0.8, ls=":")
            ax.annotate(name, (1.0, 100 * limit), xycoords=("axes fraction", "data"), fontsize=7, color="0.3",
                        xytext=(2, 0), textcoords="offset points", va="center")
        ax.set_ylabel(f"{('left', 'right')[k]} foot\nlowest point (cm)")
    axes[-1, 0].set_xlabel("time (s)")
    _legend(fig)
    return to_svg(fig, "Foot height above the floor")


@_styled
def com_plot(time: np.ndarray, height_before: np.ndarray, height_after: np.ndarray, path_before: np.ndarray,
             path_after: np.ndarray) -> str:
    """Centre of mass: height above the floor over time (T,), and the horizontal path (T, 2) seen
    from above (equal axes, start marked with a dot)."""
    fig, axes = _figure(1, 2, height=2.8, width_ratios=[1.6, 1])
    ax = axes[0, 0]
    _plot(ax, time, height_before, BEFORE, "input")
    _plot(ax, time, height_after, AFTER, "final")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("COM height (m)")
    ax = axes[0, 1]
    for path, color, name in ((path_before, BEFORE, "input"), (path_after, AFTER, "final")):
        step = -(-len(path) // MAX_POINTS)  # a smooth curve: every step-th point, and the last
        shown = np.concatenate([path[::step], path[-1:]])
        ax.plot(shown[:, 0], shown[:, 1], color=color, lw=1.4, label=name)
        ax.plot(path[:1, 0], path[:1, 1], "o", color=color, ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("horizontal path, from above", fontsize=9)
    _legend(fig)
    return to_svg(fig, "Centre of mass height and path")


@_styled
def skate_plot(time: np.ndarray, before: np.ndarray, after: np.ndarray, planted: np.ndarray,
               threshold_mps: float) -> str:
    """Horizontal speed of each foot's slower point (T, 2) while planted (T, 2) (the same frames
    for input and final), log scale, with the skate threshold dotted: a foot skates where even its
    slower point moves faster than the threshold."""
    fig, axes = _figure(2, sharex=True)
    for k, ax in enumerate(axes[:, 0]):
        _shade(ax, time, planted[:, k], "planted (final)")
        for speed, color, name in ((before, BEFORE, "input"), (after, AFTER, "final")):
            _plot(ax, time, np.where(planted[:, k], np.maximum(speed[:, k], SPEED_FLOOR_MPS), np.nan), color, name)
        ax.axhline(threshold_mps, color="0.3", lw=0.8, ls=":")
        ax.set_yscale("log")
        ax.set_ylim(SPEED_FLOOR_MPS, 5.0)
        ax.set_ylabel(f"{('left', 'right')[k]} foot\nspeed (m/s)")
    axes[-1, 0].set_xlabel("time (s)")
    _legend(fig)
    return to_svg(fig, "Skate speed of planted feet")


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of the runs of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _spans(time: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """(start, width) in seconds of each run of True in ``mask``, half a frame past its first and last frame."""
    dt = float(time[1] - time[0]) if len(time) > 1 else 1.0
    return [(time[a] - dt / 2, n * dt) for a, n in _runs(np.asarray(mask, bool))]


@_styled
def contact_timeline(time: np.ndarray, rows: Sequence[tuple[str, np.ndarray, str]]) -> str:
    """One bar row per (label, mask (T,), colour), top to bottom: where each says 'in contact'."""
    fig, axes = _figure(1, height=0.25 * len(rows) + 0.8)
    ax = axes[0, 0]
    dt = float(time[1] - time[0]) if len(time) > 1 else 1.0
    for i, (_, mask, color) in enumerate(rows):
        ax.broken_barh(_spans(time, mask), (len(rows) - 1 - i - 0.4, 0.8), color=color)
    ax.set_yticks(range(len(rows)), [r[0] for r in reversed(rows)])
    ax.set_xlim(time[0] - dt / 2, time[-1] + dt / 2)
    ax.set_xlabel("time (s)")
    return to_svg(fig, "Contact timeline")


@_styled
def error_plot(time: np.ndarray, before_mm: np.ndarray, after_mm: np.ndarray) -> str:
    """Per-frame mean joint error against the truth (T,) mm, input and final."""
    fig, axes = _figure(1, height=2.2)
    ax = axes[0, 0]
    _plot(ax, time, before_mm, BEFORE, "input")
    _plot(ax, time, after_mm, AFTER, "final")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mean joint error (mm)")
    _legend(fig)
    return to_svg(fig, "Joint position error against the truth")
