"""Progress of long runs: tqdm bars on a terminal, plain lines otherwise (a log file, CI, a pipe).

tqdm redraws its bars with carriage returns, which in a file come out as one garbled line, nested
bars worse; where stderr is not a terminal, :func:`bar` prints a line at the start, about every
tenth of the way and at the end instead.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import Any, TextIO

from tqdm import tqdm


class PlainProgress:
    """tqdm's interface (iteration, ``update``, ``close``) as plain lines: ``desc: done/total (elapsed s)``."""

    def __init__(self, iterable: Iterable[Any] | None = None, total: int | None = None, desc: str = "",
                 initial: int = 0, disable: bool = False, stream: TextIO | None = None, **_: Any) -> None:
        self.iterable, self.desc, self.n, self.disable = iterable, desc, initial, disable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total = total
        self.stream = stream or sys.stderr
        self._t0 = time.perf_counter()
        self._step = max(1, (total or 10) // 10)
        self._shown = -1
        self._show(force=True)

    def _show(self, force: bool = False) -> None:
        if self.disable or (not force and self.n - self._shown < self._step and self.n != self.total):
            return
        if self.n == self._shown:
            return
        self._shown = self.n
        total = f"/{self.total}" if self.total is not None else ""
        print(f"{self.desc}: {self.n}{total} ({time.perf_counter() - self._t0:.1f} s)", file=self.stream, flush=True)

    def update(self, n: int = 1) -> None:
        """Count ``n`` more done."""
        self.n += n
        self._show()

    def close(self) -> None:
        """The last line, if not shown yet."""
        self._show(force=True)

    def __iter__(self) -> Iterator[Any]:
        for item in self.iterable or ():
            yield item
            self.update()
        self.close()


def bar(iterable: Iterable[Any] | None = None, **kwargs: Any) -> Any:
    """A tqdm bar on a terminal, else :class:`PlainProgress`; the same keywords (``desc``, ``total``, ``disable``)."""
    if sys.stderr.isatty():
        return tqdm(iterable, **kwargs)
    return PlainProgress(iterable, **kwargs)
