"""``refine bench``: the pipeline over a data tree in the ../shared/data layout, written up as tables.

:mod:`.suite` picks the inputs and their truths, :mod:`.runner` runs them, :mod:`.aggregate` summarizes
per group, :mod:`.scaling` measures compute and memory against length in fresh processes,
:mod:`.environment` records where it ran and :mod:`.tables` writes BENCHMARKS.md and bench.json.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from ..config import RunConfig
from .aggregate import summarize_groups
from .environment import environment
from .runner import RUNS, failures, run_cases
from .scaling import DEFAULT_LENGTHS_S, TRIAL, run_scaling, there_and_back
from .suite import Case, discover, select
from .tables import REMPE, write

__all__ = ["DEFAULT_LENGTHS_S", "Case", "benchmark", "discover", "failures", "run_cases", "run_scaling", "select",
           "there_and_back", "write"]
log = logging.getLogger(__name__)


def benchmark(data: Path, config: RunConfig, command: str, *, quick: bool = False, only: list[str] | None = None,
              scaling_lengths: tuple[float, ...] = DEFAULT_LENGTHS_S,
              config_path: Path | None = None) -> dict[str, Any]:
    """Run the selected groups and the scaling series; the document :func:`.tables.write` writes.

    ``scaling_lengths`` empty: no scaling series. The series tiles ``data``/:data:`.scaling.TRIAL` (skipped
    with a warning when the tree lacks it) and runs with the config file at ``config_path``.
    """
    groups = select(discover(data), only, quick)
    runs = 1 if quick else RUNS  # the quick subset times nothing
    records = run_cases(groups, config, runs)
    trial = Path(data) / TRIAL
    scaling: list[dict[str, Any]] = []
    if scaling_lengths and trial.is_file():
        scaling = run_scaling(trial, scaling_lengths, config_path)
    elif scaling_lengths:
        log.warning("no %s in %s: scaling series skipped", TRIAL, data)
    failed = failures(records) + [f"scaling {r['seconds']:g} s: {r.get('message') or 'a stage failed'}"
                                  for r in scaling if r["status"] != "ok"]
    return {"command": command, "data": str(data), "quick": quick, "runs": runs, "environment": environment(),
            "config": config.to_dict(), "groups": summarize_groups(records), "files": records,
            "scaling_trial": str(TRIAL), "scaling_lengths": list(scaling_lengths), "scaling": scaling,
            "rempe2020": REMPE, "failures": failed}
