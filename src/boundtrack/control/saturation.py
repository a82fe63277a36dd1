"""The saturation functions sat(x, sigma) of the section "A class of saturation functions".

Each :class:`Saturation` is a function of the error x and the error gain sigma >= 1 with the
properties i) monotone increasing, ii) sat(x) x >= 0 with equality only at 0, iii) |sat| <= p.
They are registered by name; :func:`register_saturation` adds your own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..registry import Registry

ArrayFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Saturation:
    """A saturation sat(x, sigma), its derivative in x and its bound p (property iii)."""

    name: str
    func: ArrayFn
    derivative: ArrayFn
    p: float
    description: str = ""

    def __call__(self, x: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        return self.func(x, sigma)

    @property
    def bounded(self) -> bool:
        return bool(np.isfinite(self.p))


def atan_function(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    return np.arctan(s * x)


def _atan_d(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    return s / (1.0 + (s * x) ** 2)


def tanh_function(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    return np.tanh(s * x)


def _tanh_d(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    w = np.exp(-2.0 * np.abs(s * x))  # sech^2 u = 4 w / (1 + w)^2, no overflow
    return 4.0 * s * w / (1.0 + w) ** 2


def linear_function(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    return s * x


def _linear_d(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    return np.broadcast_to(s, np.shape(x)).astype(float)


def _check_saturation(name: str, sat: Saturation) -> None:
    """A registered saturation: an identifier name equal to its own, and a bound p > 0."""
    if not name.isidentifier():
        raise InputError(f"saturation name {name!r} must be a Python identifier")
    if not isinstance(sat, Saturation) or sat.name != name:
        raise InputError(f"saturation {name!r}: register a Saturation whose name is {name!r}")
    if not (sat.p > 0):
        raise InputError(f"saturation {name!r}: its bound p = {sat.p} must be > 0 (or inf)")


#: The saturations by name (see :func:`register_saturation`).
SATURATIONS: Registry[Saturation] = Registry(
    "saturation", hint="Add one with boundtrack.register_saturation()", check=_check_saturation
)


def register_saturation(sat: Saturation, *, replace: bool = False) -> Saturation:
    """Add a saturation to the registry under ``sat.name``; return it."""
    return SATURATIONS.register(sat.name, sat, replace=replace)


def get_saturation(name: str | Saturation) -> Saturation:
    """The registered saturation called ``name`` (a :class:`Saturation` passes through)."""
    if isinstance(name, Saturation):
        return name
    return SATURATIONS.get(name)


register_saturation(
    Saturation("atan", atan_function, _atan_d, np.pi / 2, "arctan(sigma x), p = pi/2")
)
register_saturation(Saturation("tanh", tanh_function, _tanh_d, 1.0, "tanh(sigma x), p = 1"))
register_saturation(
    Saturation("linear", linear_function, _linear_d, np.inf, "sigma x: no saturation (p = inf)")
)
