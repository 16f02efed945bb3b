"""Payload estimators: the Delta-MMAE banks and the comparators, behind one interface.

:class:`Estimator` is the interface, :func:`register` adds an implementation under a
controller name, :func:`lookup` finds one (importing ``"module:Class"`` names).
"""

from mmbc_casadi.estimators.base import Estimator, Sample, Setup
from mmbc_casadi.estimators.registry import lookup, register, registered

__all__ = ["Estimator", "Sample", "Setup", "lookup", "register", "registered"]
