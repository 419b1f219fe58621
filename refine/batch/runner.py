"""A whole batch: find the tasks, skip the complete ones, run the rest on an engine, write the summary."""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from ..config import RunConfig
from ..errors import InputError
from ..save import check_outdir
from .local import run_local
from .summary import write_summary
from .tasks import find_tasks
from .worker import Record, skipped_record

log = logging.getLogger(__name__)
ENGINES = ("local", "ray")


def default_jobs() -> int:
    """The CPUs this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def run_batch(input_dir: str | Path, out_dir: str | Path, config: RunConfig | None = None, *,
              jobs: int | None = None, engine: str = "local", address: str | None = None,
              pattern: str | None = None, timeout: float | None = None, force: bool = False,
              truth_dir: str | Path | None = None, progress: bool = True) -> dict[str, Any]:
    """Refine every matching file under ``input_dir`` into a mirrored tree under ``out_dir``.

    Complete results (see :mod:`refine.batch.tasks`) are skipped unless ``force``. The remaining
    files run largest first (a long file started last would finish alone) on ``jobs`` workers of
    ``engine``; each failure is recorded and the rest go on. Returns the summary document, also
    written to ``out_dir``/summary.json and summary.csv.
    """
    if engine not in ENGINES:
        raise InputError(f"--engine {engine!r}: choose one of {', '.join(ENGINES)}")
    if jobs is not None and jobs < 1:
        raise InputError(f"--jobs {jobs}: need at least 1")
    if timeout is not None and timeout <= 0:
        raise InputError(f"--timeout {timeout}: need a positive number of seconds")
    config = config or RunConfig()
    jobs = jobs or default_jobs()
    check_outdir(out_dir)
    tasks = find_tasks(input_dir, out_dir, pattern, truth_dir)
    records: list[Record] = []
    todo = []
    for task in tasks:
        record = None if force else skipped_record(task)
        if record is None:
            todo.append(task)
        else:
            records.append(record)
    todo.sort(key=lambda t: t.input.stat().st_size, reverse=True)
    log.info("%d files: %d to run on %d %s worker(s), %d complete (skipped)", len(tasks), len(todo), jobs, engine,
             len(records))
    t0 = time.perf_counter()
    failed = 0
    with logging_redirect_tqdm(), tqdm(total=len(tasks), initial=len(records), unit="file", file=sys.stderr,
                                       disable=not progress, dynamic_ncols=True) as bar:
        def on_done(record: Record) -> None:
            nonlocal failed
            if record.status == "failed":
                failed += 1
                log.warning("%s: failed: %s", record.file, record.error)
            else:
                log.debug("%s: ok in %.1f s", record.file, record.seconds)
            bar.set_postfix(failed=failed, refresh=False)
            bar.update()

        if todo and engine == "ray":
            from .ray_engine import run_ray

            records += run_ray(todo, config, jobs, timeout, address, on_done)
        elif todo:
            records += run_local(todo, config, jobs, timeout, on_done)
    doc = write_summary(out_dir, records, input_dir=str(input_dir), output_dir=str(out_dir), engine=engine,
                        jobs=jobs, wall_s=round(time.perf_counter() - t0, 3), config=config.to_dict())
    log.info("%d ok, %d failed, %d skipped in %.1f s; summary in %s", *doc["counts"].values(), doc["wall_s"],
             Path(out_dir) / "summary.json")
    return doc
