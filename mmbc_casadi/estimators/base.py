"""The one interface of every payload estimator, and the registry from controller name to class.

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

import importlib
import importlib.util
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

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
        The controller name it is registered under (class attribute, set by :func:`register`).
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


def fused_family(cls: type[Estimator]) -> str | None:
    """The fused kernel family that runs ``cls``: its own ``fused_kernel``, never an inherited one.

    A subclass of a built-in estimator that overrides ``update`` (or anything else) no longer does
    the kernel's maths, so it runs in the Python engine unless it declares ``fused_kernel`` itself.

    Parameters
    ----------
    cls : type of Estimator
        The estimator class.

    Returns
    -------
    str or None
        ``"mmbc"``, ``"smbc"``, ``"smbc-informed"``, or None (the Python engine only).
    """
    return cls.__dict__.get("fused_kernel")


def estimator_options(cls: type[Estimator], given: object, field: str) -> Any:
    """The validated options of ``cls``: its ``Options`` built from ``given``.

    Parameters
    ----------
    cls : type of Estimator
        The estimator.
    given : Options instance, Mapping, or None
        The options, or a mapping of their fields (a scenario's ``[estimators.<name>]`` table); None or
        an empty mapping: the defaults.
    field : str
        The name errors carry (``estimators.<name>``, ``options``).

    Returns
    -------
    object or None
        An instance of ``cls.Options``; None for an estimator without options.

    Raises
    ------
    ValidationError
        Options for an estimator that takes none, an unknown key (with the allowed ones), or a value its
        ``Options`` refuses.
    """
    import dataclasses

    options = cls.Options
    if options is None:
        if given:
            raise ValidationError(field, f"{cls.name or cls.__qualname__!r} takes no options of its own (its settings "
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


_REGISTRY: dict[str, type[Estimator]] = {}
E = TypeVar("E", bound=type[Estimator])


def register(name: str) -> Callable[[E], E]:
    """Class decorator: make an :class:`Estimator` subclass available under controller ``name``.

    Parameters
    ----------
    name : str
        The name scenarios use in ``controller.controllers``.

    Returns
    -------
    callable
        The decorator; it returns the class unchanged but for its ``name``.

    Raises
    ------
    ValueError
        If ``name`` is taken by another class, or the class is not an Estimator.
    """

    def decorate(cls: E) -> E:
        if not (isinstance(cls, type) and issubclass(cls, Estimator)):
            raise ValueError(f"register({name!r}): {cls!r} is not an Estimator subclass")
        other = _REGISTRY.get(name)
        if other is not None and other is not cls and other.__qualname__ != cls.__qualname__:
            raise ValueError(f"register({name!r}): the name is taken by {other.__module__}.{other.__qualname__}")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return decorate


def registered() -> tuple[str, ...]:
    """Names of every registered controller, built-in ones first."""
    _load_builtins()
    return tuple(_REGISTRY)


def lookup(name: str, folder: Path | None = None) -> type[Estimator]:
    """The class registered as ``name``, importing ``"module:Class"`` or ``"file.py:Class"`` names first.

    Parameters
    ----------
    name : str
        A registered name, or ``module:Class`` / ``path/to/file.py:Class`` (a path relative to ``folder``).
    folder : Path, optional
        Where relative file paths are resolved (the scenario file's folder); default the working directory.

    Returns
    -------
    type
        The Estimator subclass.

    Raises
    ------
    ValidationError
        If nothing is registered under ``name`` or the import fails (field ``controller.controllers``).
    """
    _load_builtins()
    if name in _REGISTRY:
        return _REGISTRY[name]
    field = "controller.controllers"
    if ":" not in name:
        raise ValidationError(field, f"unknown controller {name!r}{did_you_mean(name, _REGISTRY)}; "
                                     f"allowed: {', '.join(_REGISTRY)}, or 'module:Class'")
    where, _, attr = name.rpartition(":")
    try:
        if where.endswith(".py"):
            path = (folder or Path.cwd()) / where
            spec = importlib.util.spec_from_file_location(f"mmbc_user_{path.stem}", path)
            if spec is None or spec.loader is None or not path.is_file():
                raise ImportError(f"no file {path}")
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        else:
            module = importlib.import_module(where)
        cls = getattr(module, attr)
    except (Exception, SystemExit) as exc:  # the user's code (an exit too): report it in one line
        raise ValidationError(field, f"cannot load {name!r}: {type(exc).__name__}: {exc}") from None
    if not (isinstance(cls, type) and issubclass(cls, Estimator)):
        raise ValidationError(field, f"{name!r} is not an mmbc_casadi.estimators.Estimator subclass")
    if "name" not in vars(cls):  # its own name, never the one of the built-in it subclasses
        register(name)(cls)
    return cls


def _load_builtins() -> None:
    """Import the built-in estimators (their modules register them)."""
    from mmbc_casadi.estimators import centroid, comparators, delta_mmae, fixed  # noqa: F401
