"""The velocity-free linear filter of Eqs. (11)-(13).

    r' = U xi   (11),      xi = U e - r   (12),      so   xi' = U (e' - xi)   (13)

xi is a pseudo velocity error computed from the position error e alone: a first-order lag of e'
with time constant 1/mu_i [s]. The state is r [rad/s]; xi is an output.

Initial state. The paper does not print r(0). Its text says L-O's linear controller gives joint 2
a torque of "about 45 N.m" at the start: with r(0) = 0, xi(0) = U e(0) = 500 * 10 deg = 87.3 rad/s
and k_d2 xi_2(0) = 0.5 * 87.3 = 43.6 N.m, plus K_p e and G give ~45 N.m. With r(0) = U e(0) (xi(0)
= 0) that transient would not exist. So the default is ``"zero"`` (r(0) = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, closest

INITIAL_STATES = ("zero", "steady")


@dataclass(frozen=True)
class LinearFilter:
    """Eqs. (11)-(12) with gains U = diag{mu_i} [1/s]."""

    u: np.ndarray

    def __post_init__(self) -> None:
        u = np.asarray(self.u, dtype=float).reshape(-1)
        bad = np.flatnonzero(~(np.isfinite(u) & (u > 0)))
        if bad.size:
            k = int(bad[0])
            raise InputError(f"filter gain U: entry {k + 1} is {u[k]:g} 1/s; each mu_i must be "
                             "a finite number > 0 (the filter's pole is -mu_i)")

    def output(self, e: np.ndarray, r: np.ndarray) -> np.ndarray:
        """xi = U e - r [rad/s] (Eq. (12))."""
        return self.u * e - r

    def derivative(self, xi: np.ndarray) -> np.ndarray:
        """r' = U xi [rad/s^2] (Eq. (11))."""
        return self.u * xi

    def initial_state(self, e0: np.ndarray, mode: str | np.ndarray = "zero") -> np.ndarray:
        """r(0) [rad/s]: ``"zero"`` (xi(0) = U e(0), the paper's), ``"steady"`` (xi(0) = 0).

        A vector gives r(0) directly.
        """
        if isinstance(mode, str):
            if mode == "zero":
                return np.zeros_like(e0, dtype=float)
            if mode == "steady":
                return self.u * e0
            guess = closest(mode, INITIAL_STATES)
            raise InputError(
                f"filter initial state {mode!r} is unknown"
                + (f"; did you mean {guess!r}? Use" if guess else "; use")
                + f" one of {', '.join(INITIAL_STATES)} or a vector r(0) [rad/s]"
            )
        r0 = np.asarray(mode, dtype=float).reshape(-1)
        if r0.shape != e0.shape or not np.all(np.isfinite(r0)):
            raise InputError(f"filter initial state r(0) must be {e0.size} finite numbers [rad/s]")
        return r0

    def discrete_step(self, r: np.ndarray, e: np.ndarray, h: float) -> np.ndarray:
        """r after ``h`` [s] with e held constant (exact zero-order-hold discretization).

        r' = U (U e - r) with e fixed gives r(h) = e^{-U h} r + (1 - e^{-U h}) U e.
        """
        a = np.exp(-self.u * h)
        return a * r + (1.0 - a) * self.u * e
