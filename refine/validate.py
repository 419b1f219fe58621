"""Checks of configuration numbers: a scale, weight or limit out of range is an InputError naming its key."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from .errors import InputError


def check_numbers(config: Any, section: str, may_be_zero: tuple[str, ...] = ()) -> None:
    """Every float or int field of the dataclass ``config`` must be above 0 (inf allowed), those named in
    ``may_be_zero`` (a weight or count that turns something off) 0 or more; NaN never passes."""
    for f in fields(config):
        if f.type not in ("float", "int", float, int):  # bools, optional numbers, tuples and the rest skip
            continue
        value = getattr(config, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):  # e.g. a quoted number in a TOML file
            raise InputError(f"[{section}] {f.name} = {value!r} must be a number (see refine.{type(config).__name__})")
        zero_ok = f.name in may_be_zero
        if not (value >= 0 if zero_ok else value > 0):
            need = "0 or more" if zero_ok else "above 0"
            raise InputError(f"[{section}] {f.name} = {value!r} must be {need} (see refine.{type(config).__name__})")
