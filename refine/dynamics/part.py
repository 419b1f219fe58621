"""Part: one named piece of the NLP, a function of a window of consecutive frames."""

from __future__ import annotations

import casadi as ca

from .config import DynamicsConfig
from .reference import Reference
from .variables import Frame


class Part:
    """``expr(frames, params)`` for each window of ``window`` frames starting at :meth:`starts`;
    ``frames`` are the windows' :class:`Frame` symbols, ``params`` their reference columns."""

    name = "part"
    window = 1

    def __init__(self, ref: Reference, config: DynamicsConfig):
        self.ref, self.config = ref, config

    def starts(self, T: int) -> list[int]:
        return list(range(T - self.window + 1))

    def expr(self, frames: list[Frame], params: list[ca.SX]) -> ca.SX:
        raise NotImplementedError
