"""Desired trajectories q_d(t) with analytic first and second derivatives.

Every trajectory returns ``(q_d, q̇d, q̈d)`` in joint angles [rad, rad/s, rad/s^2] (one per
actuated joint) from :meth:`Trajectory.evaluate`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .errors import TrajectoryError

#: Up to this many joints RampedSinusoid.evaluate works on Python floats (faster than numpy).
_SCALAR_PATH_MAX_DOF = 12


class Trajectory(ABC):
    """q_d(t), q̇d(t), q̈d(t) for ``dof`` joints."""

    dof: int

    @abstractmethod
    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d [rad], q̇d [rad/s], q̈d [rad/s^2]) at time ``t`` [s]."""

    def evaluate_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows of (q_d, q̇d, q̈d) at each time in ``t``; shapes (len(t), dof)."""
        out = [self.evaluate(float(ti)) for ti in np.asarray(t)]
        return tuple(np.array([o[k] for o in out]) for k in range(3))  # type: ignore[return-value]

    @abstractmethod
    def describe(self) -> dict[str, object]:
        """JSON-serializable description (type and parameters, SI units)."""


@dataclass(frozen=True)
class RampedSinusoid(Trajectory):
    """The paper's family: per joint, a ramped offset plus a ramped sinusoid.

        q_di(t) = (A_i + B_i sin(w_i t)) (1 - exp(-a_i t^3)) + c_i

    with A, B, c [rad], w [rad/s], a [1/s^3]. The paper's q_d1 is A = 60 deg, B = 20 deg, w = 6,
    a = 3, c = 5 deg; q_d2 is A = 75 deg, B = 105 deg, w = 1.5, a = 2, c = 10 deg.
    """

    offset: np.ndarray
    ramp: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    rate: np.ndarray

    def __post_init__(self) -> None:
        arrays = {}
        for key in ("offset", "ramp", "amplitude", "omega", "rate"):
            arr = np.atleast_1d(np.asarray(getattr(self, key), dtype=float))
            if not np.all(np.isfinite(arr)):
                raise TrajectoryError(f"ramped sinusoid: {key} has non-finite values")
            arrays[key] = arr
        n = max(a.size for a in arrays.values())
        for key, arr in arrays.items():
            if arr.size == 1:
                arr = np.full(n, arr[0])
            if arr.size != n:
                raise TrajectoryError(f"ramped sinusoid: {key} has {arr.size} values, expected {n}")
            object.__setattr__(self, key, arr)
        if np.any(self.rate <= 0):
            raise TrajectoryError("ramped sinusoid: rate a [1/s^3] must be > 0")
        object.__setattr__(self, "dof", n)
        # per-joint constants as floats for the scalar path of evaluate()
        object.__setattr__(
            self,
            "_joints",
            tuple(
                zip(*(getattr(self, k).tolist() for k in ("offset", "ramp", "amplitude", "omega",
                                                          "rate")))
            ),
        )

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.dof > _SCALAR_PATH_MAX_DOF:
            return self._at(t)
        # The same formulas as _at, joint by joint on Python floats: for a few joints this costs
        # a fraction of the ~25 numpy calls on tiny arrays (it runs in every right-hand side).
        t = float(t)
        t2 = t * t
        q, qd, qdd = [], [], []
        for c, b, amp, w, a in self._joints:
            ex = math.exp(-a * (t2 * t))
            s = 1.0 - ex
            s1 = 3.0 * a * t2 * ex
            s2 = (6.0 * a * t - 9.0 * a**2 * (t2 * t2)) * ex
            sn = math.sin(w * t)
            cs = math.cos(w * t)
            g = b + amp * sn
            g1 = amp * w * cs
            g2 = -amp * w**2 * sn
            q.append(g * s + c)
            qd.append(g1 * s + g * s1)
            qdd.append(g2 * s + 2.0 * g1 * s1 + g * s2)
        return np.array(q), np.array(qd), np.array(qdd)

    def evaluate_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._at(np.asarray(t, dtype=float)[:, None])

    def _at(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a = self.rate
        w = self.omega
        ex = np.exp(-a * t**3)
        s = 1.0 - ex
        s1 = 3.0 * a * t**2 * ex
        s2 = (6.0 * a * t - 9.0 * a**2 * t**4) * ex
        sn = np.sin(w * t)
        cs = np.cos(w * t)
        g = self.ramp + self.amplitude * sn
        g1 = self.amplitude * w * cs
        g2 = -self.amplitude * w**2 * sn
        return g * s + self.offset, g1 * s + g * s1, g2 * s + 2.0 * g1 * s1 + g * s2

    def describe(self) -> dict[str, object]:
        return {
            "type": "ramped_sinusoid",
            "offset": self.offset.tolist(),
            "ramp": self.ramp.tolist(),
            "amplitude": self.amplitude.tolist(),
            "omega": self.omega.tolist(),
            "rate": self.rate.tolist(),
            "units": {"offset": "rad", "ramp": "rad", "amplitude": "rad", "omega": "rad/s",
                      "rate": "1/s^3"},
        }


def paper_trajectory() -> RampedSinusoid:
    """q_d1, q_d2 of the paper's simulation study (section "Simulation example and comparisons")."""
    d = np.deg2rad
    return RampedSinusoid(
        offset=d([5.0, 10.0]),
        ramp=d([60.0, 75.0]),
        amplitude=d([20.0, 105.0]),
        omega=np.array([6.0, 1.5]),
        rate=np.array([3.0, 2.0]),
    )
