"""Run the pipeline on each case with its truth: per-stage figures, status and seconds per second of motion,
and the heuristic contact baseline (the contacts stage alone, ``method = "heuristic"``) beside the model."""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from typing import Any

from ..config import RunConfig
from ..errors import InputError, RefineError
from ..io import load, motion_from_raw, read_raw
from ..metrics import load_truth
from ..motion import Motion
from ..pipeline import run
from .suite import Case

log = logging.getLogger(__name__)
RUNS = 2  # each file runs this many times; every stage's time is its fastest: a shared 2-core machine drifts 1.1-1.6x
# between runs of the same computation (opencap_s4_squats1__world: 0.45-0.69 s/s over the whole pipeline, a quiet
# run and one in a slow spell), and the fastest is the one least disturbed. The figures come from the first run


def baseline_config(config: RunConfig) -> RunConfig:
    """``config`` reduced to the contacts stage with the height + speed rule."""
    return dataclasses.replace(config, stages=("contacts",),
                               contacts=dataclasses.replace(config.contacts, method="heuristic"))


def load_case(case: Case, config: RunConfig) -> Motion:
    """The case's input as ``refine.load`` reads it, with the joints named in ``case.without`` left out of the
    file first (with their confidences and image keypoints), as a skeleton that lacks them would give them."""
    options = {**dataclasses.asdict(config.load), **case.load}
    if not case.without:
        return load(case.input, **options)
    raw = read_raw(case.input)
    if raw.names is None:
        raise InputError(f"{case.input}: no joint names, so no joint can be left out")
    keep = [i for i, n in enumerate(raw.names) if n not in case.without]
    per_joint = {k: v[:, keep] if v.ndim >= 2 and v.shape[1] == len(raw.names) else v for k, v in raw.extras.items()}
    raw = dataclasses.replace(raw, joints=raw.joints[:, keep], names=[raw.names[i] for i in keep], extras=per_joint,
                              confidence=None if raw.confidence is None else raw.confidence[:, keep])
    return motion_from_raw(raw, case.input, **options)


def run_case(case: Case, config: RunConfig, runs: int = RUNS) -> dict[str, Any]:
    """One file through the pipeline ``runs`` times (each stage timed by its fastest run; see :data:`RUNS`), then
    through the baseline.

    Returns a JSON-ready record: ``stages`` {name: status, seconds, s_per_s (seconds per second of
    motion), message}, ``metrics`` {stage: figures}, ``baseline`` (the heuristic contacts stage's figures).
    A file that cannot be loaded, or a stage that raises, is recorded as failed instead of stopping the suite.
    """
    record: dict[str, Any] = {"group": case.group, "file": case.name, "input": str(case.input),
                              "truth": str(case.truth) if case.truth else None, "load": case.load,
                              "without": list(case.without)}
    try:
        motion = load_case(case, config)
        truth = load_truth(case.truth) if case.truth else None
    except RefineError as exc:
        log.error("%s: cannot load: %s", case.input, exc)
        return {**record, "stages": {"load": {"status": "failed", "seconds": 0.0, "s_per_s": None,
                                              "message": str(exc)}}, "metrics": {}, "baseline": {}}
    record.update(frames=motion.n_frames, fps=motion.fps, duration_s=motion.duration,
                  root_relative=motion.root_relative)
    t0 = time.perf_counter()
    try:
        results = [run(motion, config, truth) for _ in range(runs)]
        base = run(motion, baseline_config(config), truth)
    except Exception as exc:  # a bug in a stage: record it, go on with the other files, fail the suite
        log.exception("%s: the pipeline raised", case.input)
        return {**record, "stages": {"pipeline": {"status": "failed", "seconds": time.perf_counter() - t0,
                                                  "s_per_s": None, "message": f"{type(exc).__name__}: {exc}"}},
                "metrics": {}, "baseline": {}}
    result = results[0]
    if any(json.dumps(r.metrics, default=str) != json.dumps(result.metrics, default=str) for r in results[1:]):
        log.warning("%s: the runs' figures differ (a nondeterministic stage?); the first run's are kept", case.name)
    seconds = [min(rs) for rs in zip(*([r.seconds for r in res.reports] for res in results), strict=True)]
    record["stages"] = {r.name: {"status": r.status, "seconds": t, "s_per_s": t / motion.duration,
                                 "message": r.message} for r, t in zip(result.reports, seconds, strict=True)}
    record["metrics"] = result.metrics
    record["mass_kg"], record["mass_source"] = result.mass, result.mass_source
    record["baseline"] = base.metrics.get("contacts", {})
    if result.failed:
        log.error("%s: stage %s failed: %s", case.name, result.failed.name, result.failed.message)
    return record


def run_cases(groups: dict[str, list[Case]], config: RunConfig, runs: int = RUNS) -> list[dict[str, Any]]:
    """:func:`run_case` over every case, logging progress."""
    records = []
    total = sum(len(c) for c in groups.values())
    for case in (c for cases in groups.values() for c in cases):
        log.info("[%d/%d] %s/%s", len(records) + 1, total, case.group, case.name)
        records.append(run_case(case, config, runs))
    return records


def failures(records: list[dict[str, Any]]) -> list[str]:
    """'group/file: stage: message' for every failed stage."""
    return [f"{r['group']}/{r['file']}: {name}: {s['message']}" for r in records
            for name, s in r["stages"].items() if s["status"] == "failed"]
