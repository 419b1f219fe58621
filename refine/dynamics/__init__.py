"""Reduced-dimensional dynamics (DESIGN 3.3): a centroidal trajectory optimization in CasADi/IPOPT
with contact forces at heels and toes, contact-timing refinement, and the full body brought back
onto its result.

Layout, one concept per module: :mod:`.reference` (what is tracked), :mod:`.variables` (the
per-frame unknowns and the schedule's bounds), :mod:`.constraints` and :mod:`.costs` (named parts),
:mod:`.problem` (assembly and IPOPT), :mod:`.timing` (moving stance boundaries), :mod:`.recovery`
(full-body IK), :mod:`.fit` (the stage).
"""

from .config import DynamicsConfig
from .fit import DynamicFit, dynamics_stage, fit_dynamics

__all__ = ["DynamicFit", "DynamicsConfig", "dynamics_stage", "fit_dynamics"]
