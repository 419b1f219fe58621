"""The contacts stage: per-frame contact of the four foot points, from the learned model or the rule."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

from ..floor import estimate_floor
from ..motion import Motion
from .ballistic import BallisticPrior
from .ground_line import GroundLinePrior
from .model import ContactModel
from .rule import rule_contacts
from .schedule import ContactSchedule

if TYPE_CHECKING:
    import numpy as np

    from ..config import RunConfig
    from ..pipeline import StageOutput

METHODS = ("model", "heuristic")


@dataclass(frozen=True)
class ContactsConfig:
    """method: 'model' (learned, shipped in models/) or 'heuristic' (height + smoothed speed rule);
    model_path: a model file from ``refine train-contacts`` instead of the shipped one;
    ground_line_max: with a static camera's image keypoints (MediaPipe), the model's labels are turned off
    for foot points more than this many image leg lengths above the clip's floor row (a fixed rule on top of
    the learned scores, :mod:`refine.contacts.ground_line`); None (``inf`` in a config file): off;
    jump_flights: the flight of a jump that no stance could make (the COM over the feet decelerating at twice
    gravity at take-off and landing, a parabola between) is flight whatever the model's scores say (a fixed
    rule, not learned: :mod:`refine.contacts.ballistic`); False: off."""

    method: str = "model"
    model_path: str | None = None
    ground_line_max: float | None = 0.7
    jump_flights: bool = True

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            from ..errors import InputError

            raise InputError(f"--contacts must be one of {', '.join(METHODS)}, got {self.method!r}")


@cache
def _model(path: str | None) -> ContactModel:
    return ContactModel.load(path)


def detect_contacts(motion: Motion, config: ContactsConfig | None = None, com: np.ndarray | None = None
                    ) -> ContactSchedule:
    """Contact labels (T, 4) for l_heel, l_toe, r_heel, r_toe, with per-frame probabilities and phases; ``com``
    (T, 3): the body model's COM of the motion's joints, which the jump-flight rule reads (built there if None)."""
    config = config or ContactsConfig()
    if config.method == "heuristic":
        return rule_contacts(motion, estimate_floor(motion))
    return _model(config.model_path).predict(motion, GroundLinePrior(config.ground_line_max),
                                             BallisticPrior(enabled=config.jump_flights), com)


def contacts_stage(prev: StageOutput, config: RunConfig) -> StageOutput:
    """New labels, nothing else: the motion and its provisional floor pass on unchanged (the kinematic
    stage fits the floor), so this stage's metrics differ from the input's only through the labels."""
    schedule = detect_contacts(prev.motion, config.contacts, prev.com)  # the input stage's COM of these joints
    return dataclasses.replace(prev, name="contacts", contacts=schedule,
                               solver={"method": config.contacts.method, "labels": schedule.source})
