"""The registry from controller name to estimator class: the built-ins first, then the user's.

Importing this module registers the built-in estimators (:data:`BUILTINS`) before anything
else can register, so a user's ``@register("mmbc")`` is refused instead of replacing the
built-in; a name is one class: a second class under a taken name is refused, naming both.
The built-in modules import only :mod:`mmbc_casadi.estimators.base`, never this module.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from mmbc_casadi.errors import ValidationError, did_you_mean
from mmbc_casadi.estimators.base import Estimator
from mmbc_casadi.estimators.centroid import CentroidMMAE
from mmbc_casadi.estimators.comparators import IMM, AugmentedKF, SlotineLi
from mmbc_casadi.estimators.delta_mmae import DeltaMMAE
from mmbc_casadi.estimators.fixed import FixedEstimate, Informed

_REGISTRY: dict[str, type[Estimator]] = {}
E = TypeVar("E", bound=type[Estimator])

BUILTINS: tuple[type[Estimator], ...] = (DeltaMMAE, CentroidMMAE, SlotineLi, AugmentedKF, IMM, FixedEstimate, Informed)
"""The shipped estimators, registered under their own ``name`` when this module is imported: before any user's."""


def _add(name: str, cls: type[Estimator]) -> None:
    """Register ``cls`` under ``name``, refusing a name another class holds."""
    other = _REGISTRY.get(name)
    if other is not None and other is not cls:
        raise ValidationError(f"register({name!r})", f"the name is taken by {other.__module__}.{other.__qualname__}; "
                              f"{cls.__module__}.{cls.__qualname__} needs a name of its own")
    _REGISTRY[name] = cls


for _cls in BUILTINS:
    _add(_cls.name, _cls)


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
    ValidationError
        If ``name`` is taken by another class (a built-in's name, or another class of the same name:
        both are named), or the class is not an Estimator.
    """

    def decorate(cls: E) -> E:
        if not (isinstance(cls, type) and issubclass(cls, Estimator)):
            raise ValidationError(f"register({name!r})", f"{cls!r} is not an Estimator subclass")
        _add(name, cls)
        cls.name = name
        return cls

    return decorate


def registered() -> tuple[str, ...]:
    """Names of every registered controller, built-in ones first."""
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
