"""Exceptions raised at the package's boundaries."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class MMBCError(Exception):
    """Base class of every error this package raises on purpose."""


class ValidationError(MMBCError, ValueError):
    """Bad input: the message names the field and the allowed values."""

    def __init__(self, field: str, message: str) -> None:
        field = one_line(field)
        super().__init__(f"{field}: {one_line(message)}")
        self.field = field


class KernelError(MMBCError, RuntimeError):
    """The generated kernels are missing, stale or cannot be loaded."""


class SimulationError(MMBCError, RuntimeError):
    """The simulation diverged or produced non-finite values."""


def one_line(text: str) -> str:
    """``text`` with each unprintable character (a newline in a key, say) written as its escape, ``\\n``."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """Return a ' (did you mean 'x'?)' hint, or '' when nothing is close."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def reject_unknown(table: str, given: Iterable[str], allowed: Iterable[str]) -> None:
    """Raise ValidationError for the first key of ``given`` not in ``allowed``."""
    allowed = list(allowed)
    for key in given:
        if key not in allowed:
            raise ValidationError(
                f"{table}.{key}" if table else key,
                f"unknown key{did_you_mean(key, allowed)}; allowed: {', '.join(sorted(allowed))}",
            )
