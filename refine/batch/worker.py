"""Run one task: load, refine, save, mark done; every failure becomes a status record, nothing raises.

Test hooks (environment variables, for the fault-isolation tests; no effect unless set):
``REFINE_BATCH_CRASH_ON=NAME`` kills the worker process (SIGKILL) after loading the file named NAME,
``REFINE_BATCH_SLEEP_ON=NAME`` makes it sleep an hour there, as a hung solver would.
"""

from __future__ import annotations

import logging
import os
import signal
import time
from dataclasses import asdict, dataclass, field
from typing import Any

from ..config import RunConfig
from ..errors import InputError, StageError
from ..io import load
from ..metrics import load_truth
from ..pipeline import run
from ..report import json_safe
from ..save import save
from .tasks import Task, clear_marker, is_complete, read_marker, write_marker

log = logging.getLogger(__name__)
# Final-stage figures copied into the summary (None where undefined, e.g. W-MPJPE without a truth).
HEADLINE = ("penetration_pct", "float_pct", "skate_pct", "implied_grf_max_pct_bw", "w_mpjpe_mm",
            "vgrf_total_rmse_pct_bw")


@dataclass
class Record:
    """The outcome of one file. status: ok, failed or skipped; stage: the last stage written (None: nothing)."""

    file: str
    status: str
    stage: str | None = None
    seconds: float = 0.0
    error: str = ""
    output: str = ""
    truth: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _test_hooks(task: Task) -> None:
    name = os.path.basename(task.input)
    if os.environ.get("REFINE_BATCH_CRASH_ON") == name:
        os.kill(os.getpid(), signal.SIGKILL)
    if os.environ.get("REFINE_BATCH_SLEEP_ON") == name:
        time.sleep(3600)


def _not_the_stage_failure(record: logging.LogRecord) -> bool:
    """Drop the pipeline's own line for a failed stage: its message comes back in the task's record, which the
    runner reports, once per file (as it reports a crash or a timeout, which no worker can)."""
    return record.levelno < logging.ERROR


def _refine(task: Task, config: RunConfig) -> Record:
    truth = load_truth(task.truth) if task.truth else None
    motion = load(task.input, **asdict(config.load))
    _test_hooks(task)
    pipeline_log = logging.getLogger(run.__module__)
    pipeline_log.addFilter(_not_the_stage_failure)
    try:
        result = run(motion, config, truth)
    finally:
        pipeline_log.removeFilter(_not_the_stage_failure)
    save(result, task.outdir)
    final = result.metrics[result.final.name]
    failed = result.failed
    return Record(task.name, "failed" if failed else "ok", result.final.name,
                  error=f"stage {failed.name} failed: {failed.message}" if failed else "",
                  metrics=json_safe({k: final.get(k) for k in HEADLINE}))


def run_task(task: Task, config: RunConfig) -> Record:
    """Refine ``task.input`` into ``task.outdir``; write the marker only when every stage succeeded.

    Bad input (InputError), a failed stage (the last good stage is still written) and internal
    errors all come back as a ``failed`` record with a one-line message.
    """
    t0 = time.perf_counter()
    clear_marker(task)
    try:
        record = _refine(task, config)
    except (InputError, StageError) as exc:
        record = Record(task.name, "failed", error=str(exc))
    except Exception as exc:  # an internal error on this file must not stop the batch
        log.debug("%s: internal error", task.name, exc_info=True)
        record = Record(task.name, "failed", error=f"internal error: {type(exc).__name__}: {exc}")
    record.seconds = time.perf_counter() - t0
    record.output = task.output if record.stage else ""
    record.truth = str(task.truth) if task.truth else None
    if record.status == "ok":
        write_marker(task, record.to_dict())
    return record


def failed_record(task: Task, seconds: float, message: str) -> Record:
    """A file whose worker could not say: it crashed or timed out."""
    return Record(task.name, "failed", seconds=seconds, error=message, truth=str(task.truth) if task.truth else None)


def skipped_record(task: Task) -> Record | None:
    """The record of a complete result (stage, truth and metrics as its marker has them), or None: run it."""
    if not is_complete(task):
        return None
    try:
        done = read_marker(task)
    except (OSError, ValueError):  # unreadable marker: not complete
        return None
    return Record(task.name, "skipped", done.get("stage"), 0.0, "", task.output, done.get("truth"),
                  done.get("metrics", {}))
