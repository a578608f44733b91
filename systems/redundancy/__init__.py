"""Actuator-redundancy resolution of the bi-articular arm: the math and its Drake systems.

:mod:`~powerassist.systems.redundancy.resolution` holds the vectorised numpy math (2-norm,
infinity norm, PDC, NLPDC, LP, maximum force); the other modules wrap it as Drake systems.
The math's public names are re-exported here, so ``from powerassist.systems import redundancy
as rr; rr.max_force(...)`` works.
"""

from powerassist.systems.redundancy.resolution import *  # noqa: F403
from powerassist.systems.redundancy.resolution import __all__ as _resolution_all

__all__ = list(_resolution_all)
