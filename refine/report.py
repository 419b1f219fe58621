"""metrics.json (versioned) and a self-contained report.html (figures, tables) from a Result."""

from __future__ import annotations

import html
import math
import platform
from datetime import datetime, timezone
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__, plots
from .metrics import Truth
from .metrics.accuracy import align
from .metrics.forces import GRAVITY_MPS2, implied_force
from .motion import Motion
from .skeletons import CONTACT_POINTS

if TYPE_CHECKING:
    from .pipeline import Result, StageOutput

SCHEMA_VERSION = "1.0"

# metric -> (label, unit, better: "low" | "high" | "zero" | None)
METRICS: dict[str, tuple[str, str, str | None]] = {
    "penetration_pct": ("Penetration", "% foot-point frames > 2 cm below floor", "low"),
    "penetration_max_mm": ("Max penetration depth", "mm", "low"),
    "float_pct": ("Float", "% contact foot-frames > 3 cm above their support", "low"),
    "skate_pct": ("Skate", "% contact foot-frames, both points > 0.10 m/s", "low"),
    "skate_near_floor_pct": ("Skate near floor (label-free)", "% point-frames < 5 cm, > 0.10 m/s", "low"),
    "float_pct_truth_labels": ("Float (measured contacts)", "% contact foot-frames", "low"),
    "skate_pct_truth_labels": ("Skate (measured contacts)", "% contact foot-frames", "low"),
    "implied_grf_mean_pct_bw": ("Implied GRF mean", "% body weight, supported frames, of the joints' COM", None),
    "implied_grf_max_pct_bw": ("Implied GRF max", "% body weight, of the joints' COM", "low"),
    "ballistic_pct_bw": ("Ballistic force", "% body weight, flight frames, of the joints' COM (physics: 0)", "low"),
    "com_gap_mean_mm": ("COM gap mean", "mm, written COM to the joints' body-model COM", "low"),
    "com_gap_max_mm": ("COM gap max", "mm, written COM to the joints' body-model COM", "low"),
    "residual_mean_pct_bw": ("Dynamics residual mean", "% body weight", "low"),
    "residual_max_pct_bw": ("Dynamics residual max", "% body weight", "low"),
    "joints_residual_mean_pct_bw": ("Joints' residual mean", "% body weight, the written forces against the joints' "
                                    "body-model COM", "low"),
    "joints_residual_max_pct_bw": ("Joints' residual max", "% body weight, the written forces against the joints' "
                                   "body-model COM", "low"),
    "friction_violation_pct": ("Friction-cone violations", "% stance point-frames", "low"),
    "unilateral_violation_pct": ("Pulling-force violations", "% stance point-frames", "low"),
    "w_mpjpe_mm": ("W-MPJPE", "mm, one rigid alignment", "low"),
    "w_mpjpe_sim_mm": ("W-MPJPE (similarity)", "mm, one similarity alignment", "low"),
    "pa_mpjpe_mm": ("PA-MPJPE", "mm, per-frame Procrustes", "low"),
    "feet_error_mm": ("Feet error", "mm, heel and toe points", "low"),
    "floor_normal_error_deg": ("Floor normal error", "deg from the truth's up, after the rigid alignment", "low"),
    "bone_error_pct": ("Bone length error", "% of the truth's, mean over bones", "low"),
    "bone_error_sim_max_pct": ("Worst bone length (one scale)", "% after one scale common to all bones", "low"),
    "vgrf_total_rmse_pct_bw": ("Total vertical GRF RMSE", "% body weight vs force plates", "low"),
    "vgrf_total_r": ("Total vertical GRF correlation", "Pearson r vs force plates", "high"),
    "hgrf_total_rmse_pct_bw": ("Total horizontal GRF RMSE", "% body weight vs force plates, vector error along "
                               "the floor", "low"),
    "vgrf_left_rmse_pct_bw": ("Left vertical GRF RMSE", "% body weight", "low"),
    "vgrf_left_r": ("Left vertical GRF correlation", "r", "high"),
    "vgrf_right_rmse_pct_bw": ("Right vertical GRF RMSE", "% body weight", "low"),
    "vgrf_right_r": ("Right vertical GRF correlation", "r", "high"),
    "contact_f1_left": ("Contact F1 left", "vs measured contact", "high"),
    "contact_f1_right": ("Contact F1 right", "vs measured contact", "high"),
}


def _root_relative_fact(inp: dict) -> str:
    """'False', 'True', or why the loader dropped the file's global path."""
    path = inp.get("global_path") or {}
    if path.get("kept", True):
        return str(inp.get("root_relative"))
    why = ("--global-path drop" if path.get("from") == "flag" else
           f"its feet never stop: {path.get('still_foot_speed_heights_per_s', float('nan')):.2f} body heights/s")
    return f"True (the file's global path was dropped, {why}; the path is recovered from the contacts)"


def _image_fact(inp: dict, kinematics: dict | None) -> str:
    """Whether the kinematic fit matched image keypoints, and with which camera (or the input's bearings); why
    not when it refused them, or when it did not run."""
    image = (kinematics or {}).get("image") or {}
    if image.get("bearings"):
        return ("none; the camera-frame input's own bearings are held (camera at its origin, depth loose: "
                "KinematicsConfig.bearings)")
    k = inp.get("intrinsics")
    if k is None:
        return f"not used ({inp.get('intrinsics_from', 'none')})"
    camera = f"camera fx {k[0]:.0f}, fy {k[1]:.0f}, cx {k[2]:.0f}, cy {k[3]:.0f} px ({inp.get('intrinsics_from')})"
    if "off" in image:
        return f"not used: {image['off']}; {camera}"
    if kinematics is None:
        return f"{camera}; the kinematic fit did not run"
    return f"matched by the kinematic fit; {camera}"


def json_safe(value: Any) -> Any:
    """JSON-safe: numpy scalars to Python, NaN/inf to None."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def metrics_document(result: Result) -> dict[str, Any]:
    m = result.input
    reports = {r.name: r for r in result.reports}
    stages: dict[str, Any] = {}
    for r in result.reports:
        entry: dict[str, Any] = {"status": r.status, "seconds": r.seconds, "message": r.message}
        out = next((o for o in result.outputs if o.name == r.name), None)
        if out is not None:
            entry["seconds_per_second_of_motion"] = r.seconds / m.duration
            entry["metrics"] = result.metrics[r.name]
            entry["floor"] = out.floor.to_dict()
            entry["contact_labels"] = out.contacts.source
            entry["solver"] = out.solver
        stages[r.name] = entry
    return json_safe({
        "schema_version": SCHEMA_VERSION,
        "refine_version": __version__,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "input": {"frames": m.n_frames, "fps": m.fps, "duration_s": m.duration,
                  "root_relative": m.root_relative, "body_height_m": m.body_height(), **m.source},
        "mass_kg": result.mass,
        "mass_source": result.mass_source,
        "truth": result.truth.path if result.truth is not None else None,
        "thresholds": result.config.thresholds.__dict__,
        "config": result.config.to_dict(),
        "final_stage": result.final.name,
        "failed_stage": result.failed.name if result.failed else None,
        "stages": stages,
        "status": {name: rep.status for name, rep in reports.items()},
    })


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"
    return html.escape(str(v))


def _best(values: list[Any], better: str | None) -> int | None:
    vals = [(i, v) for i, v in enumerate(values) if isinstance(v, (int, float)) and math.isfinite(v)]
    if better is None or len(vals) < 2:
        return None
    key = (lambda iv: iv[1]) if better == "low" else (lambda iv: -iv[1])
    i, v = min(vals, key=key)
    return i if sum(1 for _, w in vals if w == v) == 1 else None


def frame_errors(motion: Motion, truth: Truth) -> np.ndarray:
    """Per-frame mean joint error (mm, NaN where the truth is missing) after the one rigid alignment of
    the whole sequence that W-MPJPE uses: its mean over frames is ``w_mpjpe_mm``."""
    joints = truth.present & motion.measured()
    pred, true = motion.joints[:, joints], truth.joints[:, joints]
    ok = np.isfinite(true).all(axis=(1, 2))
    out = np.full(motion.n_frames, np.nan)
    if ok.any():
        aligned = align(pred[ok].reshape(-1, 3), true[ok].reshape(-1, 3)).reshape(pred[ok].shape)
        out[ok] = 1000 * np.linalg.norm(aligned - true[ok], axis=-1).mean(axis=1)
    return out


def _lowest_per_foot(values: np.ndarray) -> np.ndarray:
    """(T, 4) per contact point -> (T, 2) the smaller of each foot's two points."""
    return np.stack([values[:, :2].min(axis=1), values[:, 2:].min(axis=1)], axis=1)


def report_figures(result: Result) -> list[tuple[str, str]]:
    """(svg, caption) of each report figure: the input stage is 'before', the final stage 'after'.

    Vertical forces are along each stage's floor normal n, in body weights m g; the totals are what
    each centre of mass implies, m (c'' - g) . n (end frames left out), as in ``vgrf_total_*``.
    """
    before, after, truth, mass = result.outputs[0], result.final, result.truth, result.mass
    th = result.config.thresholds
    time, fps, bw = after.motion.time, after.motion.fps, mass * GRAVITY_MPS2
    stance = after.contacts.feet

    def total(out: StageOutput) -> np.ndarray:
        up = out.floor.normal / np.linalg.norm(out.floor.normal)
        f = implied_force(out.com, fps, mass, up) @ up / bw
        f[[0, -1]] = np.nan
        return f

    per_foot = None
    if after.forces is not None:
        up = after.floor.normal / np.linalg.norm(after.floor.normal)
        per_foot = np.stack([(after.forces[:, sl] @ up).sum(axis=1) for sl in (slice(0, 2), slice(2, 4))],
                            axis=1) / bw
    plates = plates_total = None
    if truth is not None and truth.grf is not None:
        t_bw = (truth.mass if np.isfinite(truth.mass) else mass) * GRAVITY_MPS2
        valid = truth.grf_valid if truth.grf_valid is not None else np.isfinite(truth.grf[..., 2])
        plates = np.where(valid, truth.grf[..., 2], np.nan) / t_bw
        plates_total = np.where(valid.all(axis=1), np.nansum(truth.grf[..., 2], axis=1), np.nan) / t_bw
    follow = "Blue (final) should follow the black force plates" if plates is not None else "Blue: the final stage"
    figures = [(plots.grf_plot(time, stance, per_foot, plates, total(before), total(after), plates_total),
                f"Vertical ground reaction force, body weights. {follow}; orange is what the input's centre of "
                "mass implies. Grey: stance of the final stage.")]

    def heights(out: StageOutput) -> np.ndarray:  # above each point's support: the floor or a raised level
        return _lowest_per_foot(out.floor.clearance(out.motion.select(CONTACT_POINTS)))

    def speeds(out: StageOutput) -> np.ndarray:
        return _lowest_per_foot(out.floor.speed_along(out.motion.select(CONTACT_POINTS), fps))

    figures += [
        (plots.foot_height_plot(time, heights(before), heights(after), stance, th.float_m, th.penetration_m),
         "Height of each foot's lowest point above its support (each stage's own floor, or a raised level of it "
         "such as a box top the foot stands on). In the grey stance "
         "phases a plausible foot sits on the zero line, between the dotted float and penetration limits."),
        (plots.skate_plot(time, speeds(before), speeds(after), stance, th.skate_speed_mps),
         "Horizontal speed of each foot's slower point while the final stage has that foot planted (the same "
         "frames for both curves). Above the dotted line the foot skates."),
        (plots.com_plot(time, before.floor.height(before.com), after.floor.height(after.com), before.com[:, :2],
                        after.com[:, :2]),
         "Whole-body centre of mass: height above the floor and horizontal path. Jitter in the input's curve "
         "is what makes its implied forces spike."),
    ]
    rows = [row for i, name in enumerate(CONTACT_POINTS)
            for row in ((f"{name} input", before.contacts.labels[:, i], plots.BEFORE),
                        (f"{name} final", after.contacts.labels[:, i], plots.AFTER))]
    if truth is not None and truth.contact is not None:
        rows += [(f"{side} foot measured", truth.contact[:, k] & truth.contact_valid[:, k], plots.TRUTH)
                 for k, side in enumerate(("left", "right"))]
    figures.append((plots.contact_timeline(time, rows),
                    f"Contact per foot point: input ({html.escape(before.contacts.source)}), final "
                    f"({html.escape(after.contacts.source)})" + (", measured (force plates, where they see the "
                                                                 "foot)" if len(rows) > 8 else "") + "."))
    if truth is not None:
        figures.append((plots.error_plot(time, frame_errors(before.motion, truth), frame_errors(after.motion, truth)),
                        "Mean joint position error against the truth per frame, after one rigid alignment of "
                        "the whole sequence (the per-frame terms of W-MPJPE): where blue is below orange the "
                        "refinement helped."))
    return figures


def _flat(d: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """Nested dict -> (dotted key, leaf value) pairs."""
    return [item for k, v in d.items()
            for item in (_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else [(f"{prefix}{k}", v)])]


def _pairs_table(pairs: list[tuple[str, Any]]) -> str:
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in pairs)
    return f"<table class=kv>{rows}</table>"


def _solver_cell(solver: dict[str, Any] | None) -> str:
    """The solver's status (and iterations) with every figure it reported folded beneath."""
    if not solver or "status" not in solver:
        return ""
    summary = html.escape(str(solver["status"]))
    if "iterations" in solver:
        summary += f", {solver['iterations']} iterations"
    return f"<details><summary>{summary}</summary>{_pairs_table(_flat(solver))}</details>"


def _thresholds_text(t: dict[str, float]) -> str:
    """The metric thresholds in words and units (``Thresholds``' fields)."""
    return (f"penetration {100 * t['penetration_m']:g} cm below the floor, float {100 * t['float_m']:g} cm above "
            f"the support, skate {t['skate_speed_mps']:g} m/s, near the floor {100 * t['near_floor_m']:g} cm, "
            f"friction coefficient {t['friction_mu']:g}")


def report_html(doc: dict[str, Any], result: Result) -> str:
    """A one-file page (no scripts, no network): figures of ``result`` (before vs after, truth where
    given), the metrics of ``doc`` per stage with the better value marked, solver statuses and timings,
    the inputs and the options used."""
    stages = [s for s, e in doc["stages"].items() if "metrics" in e]
    rows = []
    for key, (label, unit, better) in METRICS.items():
        values = [doc["stages"][s]["metrics"].get(key) for s in stages]
        if all(v is None for v in values):
            continue
        best = _best(values, better)
        cells = "".join(f'<td class="{"best" if i == best else ""}">{_fmt(v)}</td>' for i, v in enumerate(values))
        rows.append(f"<tr><th>{html.escape(label)}<div class=u>{html.escape(unit)}</div></th>{cells}</tr>")
    status_rows = "".join(
        f"<tr><th>{html.escape(s)}</th><td class=s-{e['status']}>{e['status']}</td><td>{_fmt(e['seconds'])} s</td>"
        f"<td class=l>{_solver_cell(e.get('solver'))}</td>"
        f"<td class=l>{html.escape(e.get('contact_labels') or e.get('message') or '')}</td></tr>"
        for s, e in doc["stages"].items())
    inp = doc["input"]
    facts = [("Input", inp.get("path")),
             ("Frames", f"{inp['frames']} at {inp['fps']:g} fps ({inp['duration_s']:.2f} s)"),
             ("Units / up", f"{inp.get('units')} ({inp.get('units_from')}), {inp.get('up')} ({inp.get('up_from')})"),
             ("Skeleton", "the file's joint names" if inp.get("skeleton") == "names" else inp.get("skeleton")),
             ("Synthesized joints", ", ".join(inp.get("synthesized") or []) or "none"),
             ("Root-relative", _root_relative_fact(inp)), ("Body height", f"{inp['body_height_m']:.2f} m"),
             ("Image keypoints", _image_fact(inp, doc["stages"].get("kinematics", {}).get("solver"))),
             ("Mass", f"{doc['mass_kg']:.1f} kg ({doc['mass_source']})"), ("Truth", doc.get("truth") or "none"),
             ("Stages", ", ".join(doc["config"]["stages"])), ("Contacts", doc["config"]["contacts"]["method"]),
             ("refine", f"{doc['refine_version']} (metrics schema {doc['schema_version']}), {doc['created']}")]
    thresholds = html.escape(_thresholds_text(doc["thresholds"]))
    fact_rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in facts)
    failed = doc.get("failed_stage")
    banner = (f'<p class=fail>Stage <b>{html.escape(failed)}</b> failed; results are from stage '
              f'<b>{html.escape(doc["final_stage"])}</b>.</p>') if failed else ""
    head = "".join(f"<th>{html.escape(s)}</th>" for s in stages)
    figures = "".join(f"<figure>{svg}<figcaption>{caption}</figcaption></figure>"
                      for svg, caption in report_figures(result))
    key = (f'<span style="color:{plots.BEFORE}">&#9632; input</span> <span style="color:{plots.AFTER}">&#9632; '
           f'final stage ({html.escape(doc["final_stage"])})</span> <span>&#9632; truth</span> '
           f'<span style="color:#aaa">&#9632; stance</span>')
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>refine report</title>
<style>
body{{font:14px/1.4 system-ui,sans-serif;margin:2em;max-width:70em;color:#222}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border-bottom:1px solid #ddd;padding:.35em .8em;text-align:left}}
td{{text-align:right;font-variant-numeric:tabular-nums}}.u{{font-weight:normal;color:#777;font-size:85%}}
td.l{{text-align:left}}table.kv{{margin:.3em 0;font-size:90%}}table.kv th{{font-weight:normal}}
td.best{{background:#d8f3dc;font-weight:bold}}.fail{{background:#fde2e1;padding:.6em;border-left:4px solid #c0392b}}
.s-ok{{color:#1e8449}}.s-failed{{color:#c0392b;font-weight:bold}}.s-skipped{{color:#999}}
figure{{margin:1.5em 0}}figure svg{{max-width:100%;height:auto}}figcaption{{color:#555;max-width:60em}}
.key span{{margin-right:1.2em;font-weight:bold}}
</style></head><body>
<h1>refine report</h1>{banner}
<table>{fact_rows}</table>
<h2>At a glance</h2><p class=key>{key}</p>
{figures}
<h2>Metrics per stage</h2><p>Better value per row in green. Thresholds: {thresholds}.</p>
<table><tr><th>metric</th>{head}</tr>{''.join(rows)}</table>
<h2>Stages</h2><table><tr><th>stage</th><th>status</th><th>time</th><th>solver</th>
<th>contact labels / message</th></tr>
{status_rows}</table>
<h2>Options used</h2><details open><summary>Run configuration (as in metrics.json)</summary>
{_pairs_table(_flat(doc["config"]))}</details>
</body></html>
"""
