"""The pipeline: input -> contacts -> kinematics -> dynamics, each stage a function of the last output.

A stage is ``fn(previous: StageOutput, config: RunConfig) -> StageOutput`` registered in
:data:`STAGES`. Every output (the input's too) carries a motion, contacts, a floor, a body model and
the centre of mass, so metrics compare stages like for like. Data only flows forward.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .body import BodyModel, body_and_com, qpos_from_joints
from .config import STAGE_ORDER, RunConfig
from .contacts import ContactSchedule, rule_contacts
from .contacts.stage import contacts_stage
from .dynamics import dynamics_stage
from .errors import InputError, StageError
from .floor import Floor, estimate_floor
from .io import load
from .kinematics import kinematics_stage
from .metrics import Truth, compute_metrics, load_truth
from .motion import Motion

log = logging.getLogger(__name__)
DEFAULT_MASS_KG = 70.0


@dataclass(frozen=True, eq=False)
class StageOutput:
    """What one stage hands to the next (and to metrics)."""

    name: str
    motion: Motion
    contacts: ContactSchedule
    floor: Floor
    body: BodyModel
    com: np.ndarray
    forces: np.ndarray | None = None
    force_points: np.ndarray | None = None  # where each force acts; None: at the motion's contact points
    solver: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        return f"StageOutput({self.name}: {self.motion!r}, {'forces' if self.forces is not None else 'no forces'})"


@dataclass(frozen=True)
class StageReport:
    """Status of one requested stage: ok, failed (with the error) or skipped (not in this version)."""

    name: str
    status: str
    seconds: float = 0.0
    message: str = ""


Stage = Callable[[StageOutput, RunConfig], StageOutput]
STAGES: dict[str, Stage] = {"contacts": contacts_stage, "kinematics": kinematics_stage, "dynamics": dynamics_stage}


@dataclass(eq=False)
class Result:
    """Everything a run produced: the successful stage outputs in order, reports, metrics."""

    input: Motion
    outputs: list[StageOutput]
    reports: list[StageReport]
    config: RunConfig
    mass: float
    mass_source: str
    metrics: dict[str, dict[str, Any]]
    truth: Truth | None = None

    def __repr__(self) -> str:
        stages = ", ".join(f"{r.name} {r.status}" for r in self.reports)
        return f"Result({self.input!r}; {stages}; final: {self.final.name}; mass {self.mass:.1f} kg)"

    @property
    def final(self) -> StageOutput:
        return self.outputs[-1]

    @property
    def failed(self) -> StageReport | None:
        return next((r for r in self.reports if r.status == "failed"), None)


def evaluate_input(motion: Motion, mass: float, config: RunConfig) -> StageOutput:
    """The 'input' stage: the motion as loaded, with a default floor and rule-based contacts."""
    floor = estimate_floor(motion)
    contacts = rule_contacts(motion, floor)
    floor = estimate_floor(motion, contacts.labels) if contacts.labels.any() else floor
    body, com = body_and_com(motion.joints, motion.joint_names, mass, config.sex)
    return StageOutput("input", motion, contacts, floor, body, com)


def joints_com(output: StageOutput) -> np.ndarray | None:
    """The body model's COM of the stage's joints where the stage writes another COM (dynamics), else None."""
    if output.forces is None:
        return None
    return output.body.com(qpos_from_joints(output.body, output.motion.joints, output.motion.joint_names))


def resolve_mass(config: RunConfig, truth: Truth | None) -> tuple[float, str]:
    if config.mass is not None:
        return float(config.mass), "given"
    if truth is not None and np.isfinite(truth.mass):
        return float(truth.mass), f"truth file {truth.path}"
    return DEFAULT_MASS_KG, "default (pass --mass)"


def run(motion: Motion | str | os.PathLike, config: RunConfig | None = None,
        truth: Truth | str | os.PathLike | None = None) -> Result:
    """Refine a motion through the configured stages; a failing stage stops the run, visibly.

    ``motion`` is a Motion or a pose file's path (read with ``config.load``, as ``refine.load`` reads it);
    ``truth`` a Truth or its npz path. The result always holds at least the 'input' stage; ``result.failed``
    names a failed stage.
    """
    config = config or RunConfig()
    if isinstance(motion, (str, os.PathLike)):
        motion = load(motion, **asdict(config.load))
    elif not isinstance(motion, Motion):
        raise TypeError(f"run() takes a Motion or a pose file's path, got {type(motion).__name__} "
                        "(arrays: refine.from_arrays(joints, fps, joint_names))")
    if isinstance(truth, (str, os.PathLike)):
        truth = load_truth(truth)
    if truth is not None and truth.joints.shape[0] != motion.n_frames:
        raise InputError(f"the truth has {truth.joints.shape[0]} frames, the input {motion.n_frames}: "
                         "they must match frame for frame")
    mass, mass_source = resolve_mass(config, truth)
    t0 = time.perf_counter()
    outputs = [evaluate_input(motion, mass, config)]
    reports = [StageReport("input", "ok", time.perf_counter() - t0)]
    body = outputs[0].body
    log.info("body model: %s, %.1f kg (mass: %s), %d bodies; each stage rebuilds it on its own joints", body.sex,
             body.mass, mass_source, body.mj_model.nbody - 1)
    for name in (s for s in STAGE_ORDER if s in config.stages):
        if name not in STAGES:
            log.info("stage %s is not available in this version; skipped", name)
            reports.append(StageReport(name, "skipped", 0.0, "not available in this version"))
            continue
        log.info("stage %s ...", name)
        t0 = time.perf_counter()
        try:
            outputs.append(STAGES[name](outputs[-1], config))
        except StageError as exc:
            reports.append(StageReport(name, "failed", time.perf_counter() - t0, str(exc)))
            log.error("stage %s failed: %s", name, exc)
            break
        reports.append(StageReport(name, "ok", time.perf_counter() - t0))
        log.info("stage %s done in %.2f s", name, reports[-1].seconds)
    metrics = {o.name: compute_metrics(o.motion, o.floor, o.contacts, o.com, mass, o.forces, truth,
                                       config.thresholds, joints_com(o)) for o in outputs}
    return Result(motion, outputs, reports, config, mass, mass_source, metrics, truth)
