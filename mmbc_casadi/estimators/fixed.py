"""The single-model controllers of the paper: a fixed payload estimate, or the true payload."""

from __future__ import annotations

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.estimators.base import Estimator, Sample, Setup


class FixedEstimate(Estimator):
    """The SMBC: eq. (18) with a constant payload estimate.

    Parameters
    ----------
    estimate_kg : float
        The estimate used throughout (kg); 0 is the paper's worst case.
    """

    name = "smbc"  # its registry name (estimators.registry)

    fused_kernel = "smbc"

    @classmethod
    def from_setup(cls, setup: Setup) -> FixedEstimate:
        """The scenario's ``controller.fixed_estimate_kg``."""
        return cls(estimate_kg=setup.settings.controller.fixed_estimate_kg)

    def __init__(self, *, estimate_kg: float) -> None:
        self.estimate = float(estimate_kg)

    def update(self, sample: Sample) -> float:
        """Return the fixed estimate (kg)."""
        return self.estimate


class Informed(Estimator):
    """The informed SMBC: eq. (18) with the true payload, its mass and centre-of-mass offset.

    The one controller that is told the truth: it is built from ``Setup.true_payload_kg``, which
    only a simulation (or a user who knows the payload) provides.

    Parameters
    ----------
    payload_kg : ndarray, shape (samples,)
        The true payload at every sample (kg); the last value holds after the end.
    offset_m : float
        The true centre-of-mass offset (m), used by eq. (18).
    """

    name = "smbc-informed"  # its registry name (estimators.registry)

    fused_kernel = "smbc-informed"
    uses_offset = True

    @classmethod
    def from_setup(cls, setup: Setup) -> Informed:
        """The true payload given to the setup (``true_payload_kg``, ``true_offset_m``)."""
        if setup.true_payload_kg is None:
            raise ValidationError("true_payload_kg", "the informed SMBC needs the true payload: give "
                                  "Controller(..., true_payload_kg=...) a mass (kg) or one per sample")
        return cls(payload_kg=setup.true_payload_kg, offset_m=setup.true_offset_m)

    def __init__(self, *, payload_kg: np.ndarray, offset_m: float = 0.0) -> None:
        self._truth = np.array(payload_kg, dtype=float).reshape(-1)
        self._sample = 0
        self.estimate, self.offset_estimate = float(self._truth[0]), float(offset_m)

    def update(self, sample: Sample) -> float:
        """Return the true payload at this sample (kg)."""
        self._sample = min(self._sample + 1, len(self._truth) - 1)
        self.estimate = float(self._truth[self._sample])
        return self.estimate
