"""ContactSchedule: per-frame contact of the four foot points, and its phases."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..gaps import nan_runs
from ..skeletons import CONTACT_POINTS


@dataclass(frozen=True, eq=False)
class ContactSchedule:
    """labels (T, 4) bool for ``CONTACT_POINTS`` (l_heel, l_toe, r_heel, r_toe).

    ``scores`` (T, 4) are per-frame contact probabilities or margins (None for rule-based labels);
    ``source`` says where the labels came from (shown beside every metric that uses them).
    """

    labels: np.ndarray
    scores: np.ndarray | None = None
    source: str = "unknown"
    names: tuple[str, ...] = field(default=CONTACT_POINTS)

    def __post_init__(self) -> None:
        labels = np.asarray(self.labels, dtype=bool)
        if labels.ndim != 2 or labels.shape[1] != 4:
            raise ValueError(f"contact labels must be (T, 4), got {labels.shape}")
        object.__setattr__(self, "labels", labels)

    def __repr__(self) -> str:
        share = ", ".join(f"{n} {100 * v:.0f} %" for n, v in zip(self.names, self.labels.mean(axis=0), strict=True))
        return f"ContactSchedule({len(self.labels)} frames in contact: {share}; {self.source})"

    @property
    def feet(self) -> np.ndarray:
        """(T, 2) foot-level contact [left, right]: heel or toe."""
        return np.stack([self.labels[:, 0] | self.labels[:, 1], self.labels[:, 2] | self.labels[:, 3]], axis=1)

    @property
    def flight(self) -> np.ndarray:
        """(T,) frames with no point in contact."""
        return ~self.labels.any(axis=1)

    def phases(self) -> dict[str, list[tuple[int, int]]]:
        """Stance intervals [start, end) per contact point."""
        return {n: nan_runs(self.labels[:, i]) for i, n in enumerate(self.names)}

    @staticmethod
    def from_feet(feet: np.ndarray, source: str) -> ContactSchedule:
        """Point labels from foot-level labels (T, 2): both points of a foot share its label."""
        feet = np.asarray(feet, dtype=bool)
        return ContactSchedule(np.repeat(feet, 2, axis=1), None, source)
