"""File formats: readers registered by extension (:data:`READERS`), the loader, and writers."""

from . import arrays, bvh, c3d, csvfile, trc  # noqa: F401  (importing registers the readers)
from .base import READERS, RawPose, read_raw, reader
from .load import from_arrays, load, motion_from_raw

__all__ = ["READERS", "RawPose", "from_arrays", "load", "motion_from_raw", "read_raw", "reader"]
