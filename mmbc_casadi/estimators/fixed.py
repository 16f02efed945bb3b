"""The single-model controllers of the paper: a fixed payload estimate, or the true payload."""

from __future__ import annotations

import numpy as np

from mmbc_casadi.estimators.base import Estimator, Sample, Setup, register
from mmbc_casadi.sim.plant import payload_schedule


@register("smbc")
class FixedEstimate(Estimator):
    """The SMBC: eq. (18) with a constant payload estimate.

    Parameters
    ----------
    estimate_kg : float
        The estimate used throughout (kg); 0 is the paper's worst case.
    """

    fused_kernel = "smbc"

    @classmethod
    def from_setup(cls, setup: Setup) -> FixedEstimate:
        """The scenario's ``controller.fixed_estimate_kg``."""
        return cls(estimate_kg=setup.scenario.controller.fixed_estimate_kg)

    def __init__(self, *, estimate_kg: float) -> None:
        self.estimate = float(estimate_kg)

    def update(self, sample: Sample) -> float:
        """Return the fixed estimate (kg)."""
        return self.estimate


@register("smbc-informed")
class Informed(Estimator):
    """The informed SMBC: eq. (18) with the true payload, its mass and centre-of-mass offset.

    Parameters
    ----------
    initial_kg : float
        The true payload at t0 (kg).
    offset_m : float
        The true centre-of-mass offset (m), used by eq. (18).
    """

    fused_kernel = "smbc-informed"
    uses_offset = True

    @classmethod
    def from_setup(cls, setup: Setup) -> Informed:
        """The scenario's payload at t0 and its offset."""
        payload = setup.scenario.payload
        return cls(initial_kg=float(payload_schedule(payload, np.zeros(1))[0]), offset_m=payload.offset_m)

    def __init__(self, *, initial_kg: float, offset_m: float = 0.0) -> None:
        self.estimate, self.offset_estimate = float(initial_kg), float(offset_m)

    def update(self, sample: Sample) -> float:
        """Return the true payload of ``sample`` (kg)."""
        self.estimate = sample.payload_true
        return self.estimate
