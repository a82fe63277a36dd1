"""Progress of long commands: a tqdm bar on a terminal, plain lines in logs and pipes.

A bar redrawn with carriage returns is unreadable in a log file or a CI job's output, so when
stderr is not a terminal :func:`progress_bar` returns :class:`Lines` instead: one line when the
work starts, one per stage (:meth:`Lines.set_description`) and one when it ends, with the
elapsed wall time. Both take the same calls (``update``, ``n``, ``total``, ``set_description``,
``close``).
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any


class Lines:
    """The plain-line form of a progress bar (module doc)."""

    def __init__(self, total: float, unit: str, desc: str | None, file: IO[str],
                 initial: float = 0.0) -> None:
        self.total, self.unit, self.n, self.file = total, unit, initial, file
        self.desc = desc
        self._start = time.perf_counter()
        self._closed = False
        self._say(f"started: {self._amount(total)}")

    def _amount(self, x: float) -> str:
        return f"{x:g} {self.unit}"

    def _say(self, text: str) -> None:
        label = f"{self.desc}: " if self.desc else ""
        print(f"{label}{text}", file=self.file, flush=True)

    def update(self, k: float = 1) -> None:
        self.n += k

    def set_description(self, desc: str, refresh: bool = True) -> None:  # noqa: ARG002
        if desc != self.desc:
            self.desc = desc
            self._say(f"at {self._amount(round(self.n, 6))} of {self._amount(self.total)}")

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            took = f"{time.perf_counter() - self._start:.1f} s"
            if sys.exc_info()[0] is not None:  # closed while Ctrl-C or an error goes up
                self._say(f"stopped at {self._amount(round(self.n, 6))} of "
                          f"{self._amount(self.total)} after {took}")
            else:
                self._say(f"finished in {took}")


def progress_bar(total: float, unit: str, *, disable: bool = False, desc: str | None = None,
                 file: IO[str] | None = None, **tqdm_options: Any) -> Any:
    """A tqdm bar when ``file`` (default stderr) is a terminal, else :class:`Lines`; a disabled
    tqdm bar (it prints nothing) when ``disable``."""
    from tqdm import tqdm

    out = file or sys.stderr
    if disable or out.isatty():
        return tqdm(total=total, unit=unit, disable=disable, desc=desc, file=out,
                    **tqdm_options)
    return Lines(total, unit, desc, out, initial=float(tqdm_options.get("initial", 0.0)))
