"""One error hierarchy: every problem boundtrack reports is a :class:`BoundtrackError`.

The CLI maps the two families to exit statuses: :class:`InputError` (bad input the user can fix)
exits 2, :class:`CheckFailed` (a certificate or check that did not hold) exits 1, any other
:class:`BoundtrackError` exits 3.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class BoundtrackError(Exception):
    """Base class of all errors raised by boundtrack."""

    exit_status = 3


class InputError(BoundtrackError, ValueError):
    """Input the user can fix: a file, a key, a gain, a name, a shape."""

    exit_status = 2


def closest(name: str, known: Iterable[str]) -> str | None:
    """The known name closest to ``name`` (a likely typo), or None when none is close.

    Short names are close when one edit apart (a letter changed, added, dropped or two swapped:
    ``qo`` for ``q0``, ``U`` for ``u``) and no other known name is."""
    by_lower = {str(k).lower(): str(k) for k in known}
    low = str(name).lower()
    match = difflib.get_close_matches(low, list(by_lower), n=1, cutoff=0.6)
    if match:
        return by_lower[match[0]]
    near = [k for k in by_lower if _one_edit(low, k)]
    return by_lower[near[0]] if len(near) == 1 else None


def _one_edit(a: str, b: str) -> bool:
    """Whether ``a`` and ``b`` differ by exactly one substitution, insertion, deletion or swap
    of two adjacent characters, keeping at least one character (``x`` is not one edit from
    ``u``)."""
    if a == b or abs(len(a) - len(b)) > 1 or len(a) + len(b) < 3:
        return False
    i = 0
    while i < min(len(a), len(b)) and a[i] == b[i]:
        i += 1
    if len(a) == len(b):
        swapped = a[i + 1:i + 2] + a[i:i + 1] + a[i + 2:] == b[i:]
        return a[i + 1:] == b[i + 1:] or swapped
    longer, shorter = (a, b) if len(a) > len(b) else (b, a)
    return longer[i + 1:] == shorter[i:]


class UnknownNameError(InputError, KeyError):
    """A name looked up in a registry does not exist; the message lists the known names and
    suggests the closest one ("did you mean 'liu_zhu'?")."""

    def __init__(self, kind: str, name: str, known: Iterable[str], hint: str = "") -> None:
        self.kind = kind
        self.name = name
        self.known = sorted(known)
        self.suggestion = closest(name, self.known)
        guess = f"; did you mean {self.suggestion!r}? " if self.suggestion else "; "
        msg = f"unknown {kind} {name!r}{guess}known: {', '.join(self.known) or '(none)'}"
        if hint:
            msg += f". {hint}"
        super().__init__(msg)

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class ModelError(InputError):
    """A robot description that cannot be loaded or is physically impossible."""


class GainError(InputError):
    """A controller gain that is out of range, non-finite or of the wrong length."""

    def __init__(self, gain: str, message: str, joint: str | None = None) -> None:
        self.gain = gain
        self.joint = joint
        where = f" (joint {joint!r})" if joint is not None else ""
        super().__init__(f"gain {gain}{where}: {message}")


class TrajectoryError(InputError):
    """A trajectory that is malformed or leaves the robot's position or velocity limits."""


class ConfigError(InputError):
    """An experiment, sweep or CSV file with a bad key, value, unit or line."""


class SimulationError(BoundtrackError):
    """The closed loop could not be simulated (divergence, non-finite state, integrator failure).

    ``run`` holds the :class:`~boundtrack.sim.run.Run` up to the failure when one is available, and
    ``time`` the simulated time [s] at which it happened.
    """

    def __init__(self, message: str, time: float | None = None, run: object = None) -> None:
        self.time = time
        self.run = run
        super().__init__(message)


class CheckFailed(BoundtrackError):
    """A certificate or acceptance check that did not hold (exit status 1)."""

    exit_status = 1


class MissingDependencyError(BoundtrackError):
    """An optional dependency is not installed; the message names the pip extra that adds it."""

    def __init__(self, package: str, extra: str) -> None:
        self.package = package
        self.extra = extra
        super().__init__(
            f"{package} is not installed; install it with pip install 'boundtrack[{extra}]' "
            f"(from a package index) or pip install '.[{extra}]' (in a checkout of boundtrack)"
        )


class ViewerError(BoundtrackError):
    """The viewer could not serve or render a scene (exit status 3)."""
