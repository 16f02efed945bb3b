"""The one interface of every payload estimator (the registry is :mod:`mmbc_casadi.estimators.registry`).

An estimator turns the tracking error into the payload estimate that eq. (18) uses.  The
loop calls :meth:`Estimator.update` once per control sample from the second on (the first
has no velocity estimate and no torque history yet) with a :class:`Sample`, then reads
``estimate`` (and ``offset_estimate``, ``probabilities``).  An adaptive controller with a
law of its own (Slotine-Li) also overrides :meth:`Estimator.torque`.

Adding an estimator::

    from mmbc_casadi.estimators import Estimator, register

    @register("my-estimator")
    class MyEstimator(Estimator):
        @classmethod
        def from_setup(cls, setup):
            return cls(initial_kg=setup.settings.controller.initial_estimate_kg)

        def __init__(self, *, initial_kg):
            self.estimate = initial_kg

        def update(self, sample):
            ...
            return self.estimate

then name it in a scenario, ``controllers = ["mmbc", "my-estimator"]``, after importing the
module; or name it ``"my_module:MyEstimator"`` (or ``"path/to/file.py:MyEstimator"``) and
the loop imports and registers it itself.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from mmbc_casadi.errors import ValidationError, did_you_mean
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains


@dataclass(eq=False)
class Sample:
    """What the loop hands an estimator at sample k >= 1.

    The arrays are the loop's own buffers, overwritten at the next sample: read them, do not keep them.

    Attributes
    ----------
    t : float
        Time of sample k (s).
    z : ndarray, shape (n,)
        Measured position error q_meas(t_k) - q_des(t_k) (rad).
    q : ndarray, shape (n,)
        Measured (quantized) position at sample k - 1 (rad).
    qd : ndarray, shape (n,)
        Velocity estimate at sample k - 1 (rad/s).
    tau : ndarray, shape (n,)
        Torque applied over the last period, after saturation and before noise (N m).
    qdd_des : ndarray, shape (n,)
        Desired acceleration at sample k - 1 (rad/s^2).
    q_des, qd_des : ndarray, shape (n,)
        Desired position (rad) and velocity (rad/s) at sample k - 1.
    yp_des, tau_des0 : ndarray, shape (n,), or None
        At sample k - 1, precomputed by the loop before the run (the ``desired_terms`` kernel): the
        payload regressor at the desired motion (N m/kg) and the torque the desired motion needs
        without payload (N m).  None: an estimator that needs them evaluates the kernel itself.
    yp_des_next, tau_des0_next : ndarray, shape (n,), or None
        The same at sample k (the filters' ramped torque model reads them).
    """

    t: float
    z: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    qdd_des: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    yp_des: np.ndarray | None = None
    tau_des0: np.ndarray | None = None
    yp_des_next: np.ndarray | None = None
    tau_des0_next: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Setup:
    """What an estimator is built from: the arm, the loop's gains and period, and its settings.

    Attributes
    ----------
    model : Model
        The arm and its kernels.
    gains : Gains
        The PD gains of eq. (18) (read-only arrays).
    dt : float
        Control period (s).
    settings : ControlSettings
        The validated ``controller``, ``estimator`` and ``comparators`` tables and whether the
        model compensates friction (``settings.friction``): :class:`mmbc_casadi.config.settings.ControlSettings`.
    true_payload_kg : ndarray, shape (samples,), or None
        The true payload at every sample (kg), given only to the informed SMBC (the one
        controller that is told the truth); None elsewhere.
    true_offset_m : float
        The true payload's centre-of-mass offset (m), with ``true_payload_kg``.
    options : object or None
        The estimator's own options: an instance of its ``Options`` class (validated by
        :func:`estimator_options`), or None for an estimator without one.
    """

    model: Model
    gains: Gains
    dt: float
    settings: Any
    true_payload_kg: np.ndarray | None = None
    true_offset_m: float = 0.0
    options: Any = None

    @property
    def scenario(self) -> Any:
        """Deprecated name of :attr:`settings` (its ``controller``, ``estimator`` and ``comparators`` tables)."""
        return self.settings


class Estimator(ABC):
    """A payload estimator fed by the tracking error.

    Attributes
    ----------
    name : str
        The controller name it is registered under (class attribute: a built-in's own, a plug-in's set by
        :func:`~mmbc_casadi.estimators.registry.register`).
    estimate : float
        The payload estimate a_hat (kg) that eq. (18) uses from this sample on.
    offset_estimate : float
        The payload's centre-of-mass offset estimate (m); 0 for estimators of the mass alone.
    probabilities : ndarray, shape (K,), or None
        Hypothesis probabilities of a multiple-model estimator, else None.
    Options : type or None
        Class attribute: the estimator's own options, a dataclass whose fields have defaults (its
        ``__post_init__`` may check them, raising ValueError or ValidationError); given in a scenario
        as the table ``[estimators.<name>]`` and to ``Controller(options=...)``, and handed to
        :meth:`from_setup` as ``setup.options``.  None: no options of its own.
    uses_offset : bool
        Class attribute: eq. (18) is evaluated with ``offset_estimate`` (``control_law_offset``).
    fused_kernel : str or None
        Class attribute: the fused engine's kernel family that runs this controller
        (``"mmbc"``, ``"smbc"``, ``"smbc-informed"``), or None for the Python engine only.  It is
        not inherited (:func:`fused_family`): a subclass runs fused only if it declares it again,
        saying that its maths is still the kernel's.
    """

    name: ClassVar[str] = ""
    Options: ClassVar[type | None] = None
    uses_offset: ClassVar[bool] = False
    fused_kernel: ClassVar[str | None] = None
    estimate: float = 0.0
    offset_estimate: float = 0.0
    probabilities: np.ndarray | None = None

    @classmethod
    @abstractmethod
    def from_setup(cls, setup: Setup) -> Estimator:
        """Build the estimator for one run.

        Parameters
        ----------
        setup : Setup
            The arm, gains, period and scenario of the run.

        Returns
        -------
        Estimator
            A fresh estimator, its ``estimate`` the initial one.
        """

    @abstractmethod
    def update(self, sample: Sample) -> float:
        """Process one sample.

        Parameters
        ----------
        sample : Sample
            This sample's measurement and the previous sample's state.

        Returns
        -------
        float
            The new payload estimate a_hat (kg), also stored in ``estimate``.

        Raises
        ------
        SimulationError
            When the estimator's state stops being finite (e.g. a NaN measurement).
        """

    def torque(self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray,
               qdd_des: np.ndarray) -> np.ndarray | None:
        """An adaptive controller's own torque (N m), or None to use eq. (18) with ``estimate``.

        Parameters
        ----------
        q, qd : ndarray, shape (n,)
            Measured position (rad) and velocity estimate (rad/s) now.
        q_des, qd_des, qdd_des : ndarray, shape (n,)
            Desired position (rad), velocity (rad/s) and acceleration (rad/s^2) now.

        Returns
        -------
        ndarray or None
            The commanded torque before saturation, or None.
        """
        return None


def fused_family(estimator: type[Estimator]) -> str | None:
    """The fused kernel family that runs ``cls``: its own ``fused_kernel``, never an inherited one.

    A subclass of a built-in estimator that overrides ``update`` (or anything else) no longer does
    the kernel's maths, so it runs in the Python engine unless it declares ``fused_kernel`` itself.

    Parameters
    ----------
    estimator : type of Estimator
        The estimator class.

    Returns
    -------
    str or None
        ``"mmbc"``, ``"smbc"``, ``"smbc-informed"``, or None (the Python engine only).
    """
    return estimator.__dict__.get("fused_kernel")


def estimator_options(estimator: type[Estimator], given: object, field: str) -> Any:
    """The validated options of ``estimator``: its ``Options`` built from ``given``.

    Parameters
    ----------
    estimator : type of Estimator
        The estimator.
    given : Options instance, Mapping, or None
        The options, or a mapping of their fields (a scenario's ``[estimators.<name>]`` table); None or
        an empty mapping: the defaults.
    field : str
        The name errors carry (``estimators.<name>``, ``options``).

    Returns
    -------
    object or None
        An instance of ``estimator.Options``; None for an estimator without options.

    Raises
    ------
    ValidationError
        Options for an estimator that takes none, an unknown key (with the allowed ones), or a value its
        ``Options`` refuses.
    """
    import dataclasses

    options = estimator.Options
    if options is None:
        if given:
            name = estimator.name or estimator.__qualname__
            raise ValidationError(field, f"{name!r} takes no options of its own (its settings "
                                  "are the scenario's [controller], [estimator] and [comparators] tables)")
        return None
    if isinstance(given, options):
        return given
    if given is not None and not isinstance(given, Mapping):
        raise ValidationError(field, f"expected a table of options, got {type(given).__name__}")
    table = dict(given or {})
    names = [f.name for f in dataclasses.fields(options)] if dataclasses.is_dataclass(options) else []
    for key in table:
        if key not in names:
            raise ValidationError(f"{field}.{key}", f"unknown option{did_you_mean(key, names)}; allowed: "
                                  f"{', '.join(names)}")
    try:
        return options(**table)
    except ValidationError:
        raise
    except (TypeError, ValueError) as exc:
        raise ValidationError(field, str(exc)) from None
