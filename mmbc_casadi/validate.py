"""The package's one set of input validators: numbers, integers, booleans, choices, lists.

Every validator takes the name of the field it checks (``"payload.mass_kg"``, ``"q"``) and
either returns the value in its canonical type or raises
:class:`~mmbc_casadi.errors.ValidationError` with a one-line message that starts with that
name and says what is allowed, e.g. ``payload.mass_kg: must be in [0, 10] kg, got -1``.
This module is the bottom layer: it imports only the standard library, numpy and
:mod:`mmbc_casadi.errors`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.errors import ValidationError, did_you_mean

__all__ = ["arm_source", "boolean", "integer", "items", "number", "numbers", "one_of", "optional_text", "vector"]


def _got(value: object) -> str:
    return f"{type(value).__name__} {value!r}"


def _is_real(value: object) -> bool:
    """A real number: Python or numpy int or float, or a 0-d numeric array; never a bool."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, float, np.integer, np.floating)):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"


def _bounds(low: float, high: float, open_low: bool, open_high: bool, unit: str) -> str:
    """``[0, 10] kg``, ``(0, 1]``, ``>= 0 kg`` or ``< 1``: the allowed range, for a message."""
    u = f" {unit}" if unit else ""
    if math.isfinite(low) and math.isfinite(high):
        return f"in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}{u}"
    if math.isfinite(low):
        return f"{'>' if open_low else '>='} {low:g}{u}"
    return f"{'<' if open_high else '<='} {high:g}{u}"


def number(field: str, value: object, low: float = -math.inf, high: float = math.inf, *,
           open_low: bool = False, open_high: bool = False, unit: str = "") -> float:
    """``value`` as a finite float within the bounds.

    Parameters
    ----------
    field : str
        The name the message starts with.
    value : object
        An int or float (Python or numpy, or a 0-d array); a bool is not a number.
    low, high : float
        The bounds, in ``unit``; infinite bounds are not checked.
    open_low, open_high : bool
        Exclude the bound itself (``(0, 1]``).
    unit : str
        The unit of the value and bounds (``"kg"``), shown in the message.

    Returns
    -------
    float
        The value, in ``unit``.

    Raises
    ------
    ValidationError
        ``expected a number, got str 'heavy'``, ``must be finite, got nan`` or
        ``must be in [0, 10] kg, got -1``.
    """
    if not _is_real(value):
        raise ValidationError(field, f"expected a number, got {_got(value)}")
    try:
        x = float(value)  # type: ignore[arg-type]
    except OverflowError:  # an int beyond the float range
        raise ValidationError(field, f"must be finite, got an integer of {len(str(abs(int(value))))} digits") from None
    if not math.isfinite(x):
        raise ValidationError(field, f"must be finite, got {x}")
    if x < low or x > high or (open_low and x == low) or (open_high and x == high):
        raise ValidationError(field, f"must be {_bounds(low, high, open_low, open_high, unit)}, got {_shown(x)}")
    return x


def _shown(x: float) -> str:
    """``x`` as ``%g`` writes it when that is exact (``-1``, ``2.5``), else every digit it needs (``10.000001``):
    a value just past a bound never reads as the bound."""
    short = f"{x:g}"
    return short if float(short) == x else repr(x)


def integer(field: str, value: object, low: float = -math.inf, high: float = math.inf) -> int:
    """``value`` as an int in the closed range [low, high].

    Parameters
    ----------
    field : str
        The name the message starts with.
    value : object
        A Python or numpy integer; a float (even 2.0) or a bool is not an integer.
    low, high : float
        The bounds (inclusive); infinite bounds are not checked.

    Returns
    -------
    int

    Raises
    ------
    ValidationError
        ``expected an integer, got float 2.5`` or ``must be in [1, 1000], got 0``.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValidationError(field, f"expected an integer, got {_got(value)}")
    v = int(value)
    if not low <= v <= high:
        rng = (f"in [{low}, {high}]" if math.isfinite(low) and math.isfinite(high)
               else f">= {low}" if math.isfinite(low) else f"<= {high}")
        raise ValidationError(field, f"must be {rng}, got {v}")
    return v


def boolean(field: str, value: object) -> bool:
    """``value`` if it is a bool (``true``/``false`` in TOML); 0 and 1 are not.

    Raises
    ------
    ValidationError
        ``expected true or false, got 'yes'``.
    """
    if isinstance(value, np.bool_):
        return bool(value)
    if not isinstance(value, bool):
        raise ValidationError(field, f"expected true or false, got {value!r:.60}")
    return value


MAX_PATH_CHARS = 4096
"""The longest path a name argument may be (Linux's PATH_MAX); each part at most 255 characters (NAME_MAX)."""


def arm_source(field: str, value: object) -> str | Path:
    """An arm named by a built-in name or a parameter file path (``str`` or ``os.PathLike``), checked for its type
    and length before any file is touched.

    Raises
    ------
    ValidationError
        ``expected a model name or a parameter file path, got int 5``, or a path too long to exist.
    """
    if isinstance(value, os.PathLike) and not isinstance(value, Path):
        value = os.fspath(value)
    if not isinstance(value, (str, Path)):
        raise ValidationError(field, f"expected a model name or a parameter file path, got {_got(value)}")
    text = str(value)
    if len(text) > MAX_PATH_CHARS or any(len(part) > 255 for part in Path(text).parts):
        raise ValidationError(field, f"a path of {len(text)} characters ({text[:40]}...) is too long to name a file "
                              f"(at most {MAX_PATH_CHARS}, 255 a part)")
    return value


def optional_text(field: str, value: object) -> str | None:
    """``value`` if it is a string or None (a URDF link's name, say).

    Raises
    ------
    ValidationError
        ``expected a string or None, got int 5``.
    """
    if value is not None and not isinstance(value, str):
        raise ValidationError(field, f"expected a string or None, got {_got(value)}")
    return value


def one_of(field: str, value: object, choices: Sequence[str]) -> str:
    """``value`` if it is one of the strings ``choices``.

    Raises
    ------
    ValidationError
        ``got 'quintc' (did you mean 'quintic'?); allowed: quintic, cubic``.
    """
    if not isinstance(value, str) or value not in choices:
        hint = did_you_mean(value, choices) if isinstance(value, str) else ""
        raise ValidationError(field, f"got {value!r}{hint}; allowed: {', '.join(choices)}")
    return value


def items(field: str, value: object, n: int | None = None, min_len: int = 0) -> list[Any]:
    """``value`` as a list (a list or tuple) of exactly ``n`` or at least ``min_len`` items.

    Raises
    ------
    ValidationError
        ``expected a list, got str 'a'``, ``expected 3 values, got 2`` or
        ``expected at least 2 values, got 1``.
    """
    if not isinstance(value, (list, tuple)):
        raise ValidationError(field, f"expected a list, got {_got(value)}")
    if n is not None and len(value) != n:
        raise ValidationError(field, f"expected {n} values, got {len(value)}")
    if len(value) < min_len:
        raise ValidationError(field, f"expected at least {min_len} values, got {len(value)}")
    return list(value)


def numbers(field: str, value: object, n: int | None = None, min_len: int = 0, low: float = -math.inf,
            high: float = math.inf, *, open_low: bool = False, open_high: bool = False,
            unit: str = "") -> list[float]:
    """A list of numbers, each checked by :func:`number` and named ``field[i]``.

    Parameters
    ----------
    field : str
        The list's name; an element's is ``field[i]``.
    value : object
        A list or tuple.
    n, min_len : int
        Exactly ``n`` elements (when given), at least ``min_len``.
    low, high, open_low, open_high, unit
        Each element's range and unit, as in :func:`number`.

    Returns
    -------
    list of float
    """
    return [number(f"{field}[{i}]", v, low, high, open_low=open_low, open_high=open_high, unit=unit)
            for i, v in enumerate(items(field, value, n, min_len))]


def vector(field: str, value: object, n: int) -> np.ndarray:
    """``value`` (any array-like) as a finite float array of shape (n,).

    Raises
    ------
    ValidationError
        ``expected 3 numbers, got 'abc'``, ``expected shape (3,), got (2,)`` or
        ``must be finite, got [0.0, nan, 0.0]``.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValidationError(field, f"expected {n} numbers, got {value!r}") from None
    if arr.shape != (n,):
        raise ValidationError(field, f"expected shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValidationError(field, f"must be finite, got {arr.tolist()}")
    return arr
