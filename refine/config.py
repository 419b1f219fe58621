"""Typed configuration with defaults, and loading it from TOML.

A config file mirrors the dataclasses::

    mass = 72.0           # kg
    stages = ["contacts", "kinematics", "dynamics"]

    [load]
    max_gap_s = 0.25      # longest NaN gap that is interpolated, s

    [contacts]
    method = "model"      # or "heuristic"

    [kinematics]
    sigma_data_m = 0.03   # expected input noise, m

    [dynamics]
    com_sigma_estimated_m = 0.04   # COM tracking scale for estimated input, m

    [thresholds]
    penetration_m = 0.02
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .contacts.stage import ContactsConfig
from .dynamics.config import DynamicsConfig
from .errors import InputError
from .kinematics.solve import KinematicsConfig
from .metrics.plausibility import Thresholds
from .validate import check_numbers

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

STAGE_ORDER: tuple[str, ...] = ("contacts", "kinematics", "dynamics")


@dataclass(frozen=True)
class LoadConfig:
    """How a pose file is read; None = take it from the file or infer it."""

    skeleton: str | None = None
    fps: float | None = None
    up: str | None = None
    units: str | float | None = None  # 'm', 'cm', 'mm', 'inch', 'cmu' or metres per unit
    max_gap_s: float = 0.25
    global_path: str | None = None  # 'keep', 'drop'; None: dropped when its feet never stop (refine.inference)
    intrinsics: tuple[float, ...] | None = None  # camera of the image keypoints: fx, fy, cx, cy or f, pixels; () none

    def __post_init__(self) -> None:
        check_numbers(self, "load", ("max_gap_s",))  # 0: no gap is filled


@dataclass(frozen=True)
class RunConfig:
    """Options of one refinement run.

    mass : body mass in kg (None: the truth's mass when a truth file has one, else 70 kg).
    sex : 'male' or 'female' de Leva segment table.
    stages : stages to run after loading, in order; ones this version lacks are reported skipped.
    """

    mass: float | None = None
    sex: str = "male"
    stages: tuple[str, ...] = STAGE_ORDER
    load: LoadConfig = field(default_factory=LoadConfig)
    contacts: ContactsConfig = field(default_factory=ContactsConfig)
    kinematics: KinematicsConfig = field(default_factory=KinematicsConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    thresholds: Thresholds = field(default_factory=Thresholds)

    def __post_init__(self) -> None:
        if isinstance(self.stages, str):
            raise InputError(f"stages must be a sequence of stage names, e.g. {STAGE_ORDER}, got {self.stages!r}")
        unknown = [s for s in self.stages if s not in STAGE_ORDER]
        if unknown:
            raise InputError(f"unknown stage(s) {', '.join(unknown)}; stages are {', '.join(STAGE_ORDER)}")
        if "dynamics" in self.stages and "kinematics" not in self.stages:
            raise InputError("the dynamics stage needs the kinematics stage's skeleton and floor: --stages "
                             "contacts,kinematics,dynamics (the default)")
        if self.mass is not None and not (20.0 <= self.mass <= 250.0):
            raise InputError(f"--mass {self.mass} kg is outside 20..250 kg")
        if self.sex not in ("male", "female"):
            raise InputError(f"--sex must be male or female, got {self.sex!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


SECTIONS: dict[str, type] = {"load": LoadConfig, "contacts": ContactsConfig, "kinematics": KinematicsConfig,
                             "dynamics": DynamicsConfig, "thresholds": Thresholds}


def _build(cls: type, data: dict[str, Any], where: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise InputError(f"config {where}: unknown key {key!r}; known: {', '.join(fields)}")
        sub = SECTIONS.get(key) if cls is RunConfig else None
        if sub is not None:
            if not isinstance(value, dict):
                raise InputError(f"config {where}: [{key}] must be a table")
            value = _build(sub, value, f"{where}[{key}]")
        else:
            value = _typed(value, str(fields[key].type), f"config {where}: {key} = {value!r}")
        kwargs[key] = value
    return cls(**kwargs)


_KINDS = {"float": ((int, float), "a number"), "int": ((int,), "a whole number"), "bool": ((bool,), "true or false"),
          "str": ((str,), "a string")}


def _typed(value: Any, annotation: str, what: str) -> Any:
    """A TOML value checked against its field's annotated type ('float', 'str | None', 'tuple[float, ...] | None',
    ...; an int is a float, a list a tuple); anything else is an InputError saying what is wanted (a quoted number,
    or "yes" for a bool, passed on as garbage)."""

    def fits(v: Any, kind: str) -> bool:
        return isinstance(v, bool) == (kind == "bool") and isinstance(v, _KINDS[kind][0])

    wanted = []
    for option in (a.strip() for a in annotation.split("|")):
        if option == "None":
            continue
        if option.startswith("tuple[") and option.endswith(", ...]"):
            kind = option[len("tuple["):-len(", ...]")]
            wanted.append(f"a list of {_KINDS[kind][1].removeprefix('a ')}s")
            if isinstance(value, list) and all(fits(v, kind) for v in value):
                return tuple(value)
        else:
            wanted.append(_KINDS[option][1])
            if fits(value, option):
                return value
    raise InputError(f"{what} must be {' or '.join(wanted)}")


def load_config(path: str | Path | None, **overrides: Any) -> RunConfig:
    """RunConfig from a TOML file (or defaults), then non-None keyword overrides (CLI flags)."""
    data: dict[str, Any] = {}
    if path is not None:
        try:
            data = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise InputError(f"--config {path}: no such file") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"--config {path}: invalid TOML ({exc})") from None
    config = _build(RunConfig, data, str(path or "defaults"))
    top = {}
    for key, value in overrides.items():
        if key in SECTIONS and isinstance(value, dict):
            section = {k: v for k, v in value.items() if v is not None}
            if section:
                top[key] = dataclasses.replace(getattr(config, key), **section)
        elif value is not None:
            top[key] = value
    return dataclasses.replace(config, **top)
