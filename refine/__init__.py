"""refine: physics-based refinement of 3D human motion.

Typical use::

    import refine
    motion = refine.load("walk.c3d")             # any format, any common skeleton -> metres, +Z up
    motion = refine.from_arrays(xyz, fps=30, skeleton="mediapipe33")  # arrays in memory, read the same way
    result = refine.run(motion)                  # contacts -> kinematics -> dynamics
    refine.save(result, "out/")                  # result.npz, metrics.json, report.html
"""

__version__ = "0.1.0"

import os

# The solvers factor banded systems that a second BLAS thread makes slower, not faster (measured:
# 1.2x the wall time, 2.4x the CPU), and parallel runs then oversubscribe the cores. One thread,
# unless the user chose otherwise; this only takes effect if numpy is not imported yet.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .config import LoadConfig, RunConfig, load_config
from .contacts.stage import ContactsConfig, detect_contacts
from .dynamics import DynamicFit, DynamicsConfig, fit_dynamics
from .errors import InputError, RefineError, StageError
from .io import from_arrays, load
from .kinematics import KinematicFit, KinematicsConfig, fit_kinematics
from .metrics import load_truth
from .motion import Motion
from .pipeline import Result, run
from .save import save

__all__ = ["ContactsConfig", "DynamicFit", "DynamicsConfig", "InputError", "KinematicFit", "KinematicsConfig",
           "LoadConfig", "Motion", "RefineError", "Result", "RunConfig", "StageError", "__version__", "detect_contacts",
           "fit_dynamics", "fit_kinematics", "from_arrays", "load", "load_config", "load_truth", "run", "save"]
