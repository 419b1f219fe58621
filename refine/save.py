"""Writing a run's outputs: result.npz, metrics.json, report.html, each atomically."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from .errors import InputError
from .io.atomic import write_text_atomic
from .io.writers import write_result_npz
from .pipeline import Result
from .report import metrics_document, report_html

log = logging.getLogger(__name__)
OUTPUT_FILES = ("result.npz", "metrics.json", "report.html")


def check_outdir(outdir: str | Path) -> Path:
    """``outdir`` as a Path, or :class:`InputError` when it cannot be the outputs' directory: a file stands
    there, or the nearest folder that exists above it is not writable (checked before the run, which may be long;
    nothing is created)."""
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise InputError(f"-o {outdir}: a file of that name exists, and the outputs go into a directory; choose "
                         "another -o")
    above = outdir
    while not above.exists():
        above = above.parent
    if not os.access(above, os.W_OK | os.X_OK):
        raise InputError(f"-o {outdir}: cannot write into {above}; choose another -o")
    return outdir


def save(result: Result, outdir: str | Path) -> dict[str, Path]:
    """Write the three outputs into ``outdir`` (created); never overwrites the input file."""
    outdir = check_outdir(outdir)
    paths = {name: outdir / name for name in OUTPUT_FILES}
    src = result.input.source.get("path")
    if src and any(Path(src).resolve() == p.resolve() for p in paths.values()):
        raise InputError(f"output would overwrite the input {src}; choose another -o directory")
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"-o {outdir}: cannot create it ({exc.strerror}); choose another -o") from None
    doc = metrics_document(result)
    write_result_npz(result, paths["result.npz"])
    write_text_atomic(paths["metrics.json"], json.dumps(doc, indent=2))
    write_text_atomic(paths["report.html"], report_html(doc, result))
    log.info("wrote %s", ", ".join(str(p) for p in paths.values()))
    return paths
