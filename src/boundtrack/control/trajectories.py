"""Desired trajectories q_d(t) with analytic first and second derivatives.

Every trajectory returns ``(q_d, q̇d, q̈d)`` in joint angles [rad, rad/s, rad/s^2] (one per
actuated joint) from :meth:`Trajectory.evaluate`, and knows an upper bound of its jerk
:meth:`Trajectory.jerk_bound` [rad/s^3], from which :meth:`Trajectory.bounds` turns maxima on a
time grid into guaranteed bounds (Eq. (9)).

Families (:data:`TRAJECTORIES`, built by name with :func:`make_trajectory`):

- ``ramped_sinusoid`` (:class:`RampedSinusoid`): the paper's q_d1, q_d2 generalized per joint;
- ``sinusoid`` (:class:`Sinusoid`): c + A sin(w t + phi) per joint;
- ``minimum_jerk`` (:class:`MinimumJerk`): rest-to-rest quintic moves through waypoints;
- ``spline`` (:class:`SplineTrajectory`, :func:`spline_from_csv`): a quintic spline through
  waypoints (for instance read from CSV) with zero velocity and acceleration at both ends.

Before the first and after the last waypoint the waypoint families hold their end point.
:func:`check_limits` rejects a trajectory that leaves a robot's position or velocity limits,
naming the joint and the time.
"""

from __future__ import annotations

import csv
import functools
import io
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .._checks import check_keys, check_number
from .._io import existing_file
from ..errors import ConfigError, InputError, TrajectoryError, closest
from ..registry import Registry

if TYPE_CHECKING:
    from ..model.robot import Robot


@dataclass(frozen=True)
class TrajectoryBounds:
    """Upper bounds of a trajectory on [0, duration] (Eq. (9)) and its range per joint.

    Norms are Euclidean over joints: ``q_norm`` >= ||q_d(t)||, ``qd_norm`` >= ||q̇d(t)||,
    ``qdd_norm`` >= ||q̈d(t)|| for every t in [0, duration]; per joint ``qd_abs`` >= |q̇di(t)|,
    ``qdd_abs`` >= |q̈di(t)|, and [``q_min``, ``q_max``] contains q_di(t). ``method`` says how they
    were obtained: the maxima on a grid of spacing ``spacing`` [s] plus spacing/2 times a bound of
    the next derivative (guaranteed when ``jerk_guaranteed``, the jerk bound being analytic).
    """

    duration: float
    q_norm: float
    qd_norm: float
    qdd_norm: float
    q_min: np.ndarray
    q_max: np.ndarray
    qd_abs: np.ndarray
    qdd_abs: np.ndarray
    jerk: np.ndarray
    spacing: float
    jerk_guaranteed: bool

    @property
    def method(self) -> str:
        kind = "analytic jerk bound" if self.jerk_guaranteed else "jerk estimated from samples"
        return f"grid maxima (spacing {self.spacing:.3g} s) + spacing/2 x derivative bound ({kind})"

    def to_dict(self) -> dict[str, object]:
        return {
            "duration": self.duration,
            "q_norm": self.q_norm,
            "qd_norm": self.qd_norm,
            "qdd_norm": self.qdd_norm,
            "q_min": self.q_min.tolist(),
            "q_max": self.q_max.tolist(),
            "qd_abs": self.qd_abs.tolist(),
            "qdd_abs": self.qdd_abs.tolist(),
            "jerk": self.jerk.tolist(),
            "method": self.method,
        }


#: Most points of a checking grid (the limit check and the bounds of Eq. (9)): 1e7 points of
#: 1 ms cover 10^4 s (2.8 h); a longer duration is refused rather than allocated.
MAX_GRID_POINTS = 10_000_000


def time_grid(duration: float, spacing: float | None = None) -> np.ndarray:
    """A uniform grid on [0, duration] with spacing at most ``spacing`` [s] (default 1 ms, and
    at least 2001 points, at most :data:`MAX_GRID_POINTS`)."""
    check_number(duration, "duration", "s", lower=0.0, strict=True, error=TrajectoryError)
    if spacing is not None:
        check_number(spacing, "spacing (of the time grid)", "s", lower=0.0, strict=True,
                     error=TrajectoryError)
    h = 1e-3 if spacing is None else float(spacing)
    steps = duration / h  # a float: 1e308 s / 1 ms is inf, which no int holds
    n = max(2001, math.ceil(steps) + 1) if steps < MAX_GRID_POINTS else steps + 1
    if n > MAX_GRID_POINTS:
        raise TrajectoryError(
            f"checking q_d over {duration:g} s on a {h:g} s grid needs {n:.3g} samples (at most "
            f"{MAX_GRID_POINTS:.0e}): the longest duration checked is "
            f"{(MAX_GRID_POINTS - 1) * h:g} s; shorten the duration"
        )
    return np.linspace(0.0, duration, n)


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

    def title(self) -> str:
        """The trajectory as ``track`` and ``compare`` print it: its type, as an experiment
        file's ``[trajectory] type`` names it, with its source file when it has one."""
        d = self.describe()
        source = d.get("source")
        return f"{d['type']} (from {source})" if source else str(d["type"])

    def jerk_bound(self) -> np.ndarray | None:
        """Per joint, an upper bound of |d^3 q_di / dt^3| over all t [rad/s^3]; None if unknown."""
        return None

    def jerk_many(self, t: np.ndarray) -> np.ndarray | None:
        """Rows of the jerk d^3 q_d / dt^3 at each time in ``t`` (len(t), dof) [rad/s^3]; None
        if the family does not give it."""
        return None

    def derivative_bounds(self, t0: np.ndarray, t1: np.ndarray) -> np.ndarray | None:
        """Upper bounds of |q̈d|, |d^3 q_d / dt^3| and |d^4 q_d / dt^4| over each interval
        [t0_k, t1_k] [s] (0 <= t0_k <= t1_k), shape (len(t0), 3, dof) [rad/s^2, rad/s^3,
        rad/s^4]; None if the family does not give them (with :meth:`jerk_many` they bound
        q̇d and q̈d over short intervals to second order)."""
        return None

    def bounds(self, duration: float, spacing: float | None = None) -> TrajectoryBounds:
        """Guaranteed bounds of Eq. (9) on [0, ``duration``] (see :class:`TrajectoryBounds`).

        Grid maxima are raised by h/2 times a bound of the next derivative (|f(t) - f(t_k)| <=
        |t - t_k| sup|f'| for the nearest grid time t_k), starting from :meth:`jerk_bound`. A
        trajectory without an analytic jerk bound gets one from finite differences of q̈d on the
        grid, doubled; the result is then an estimate (``jerk_guaranteed`` False).
        """
        t = time_grid(duration, spacing)
        h = float(t[1] - t[0])
        q, qd, qdd = self.evaluate_many(t)
        jerk = self.jerk_bound()
        guaranteed = jerk is not None
        if jerk is None:
            jerk = 2.0 * np.max(np.abs(np.diff(qdd, axis=0)), axis=0) / h
        jerk = np.asarray(jerk, dtype=float)
        half = 0.5 * h
        qdd_abs = np.max(np.abs(qdd), axis=0) + half * jerk
        qd_abs = np.max(np.abs(qd), axis=0) + half * qdd_abs
        return TrajectoryBounds(
            duration=float(duration),
            q_norm=float(np.max(np.linalg.norm(q, axis=1)) + half * np.linalg.norm(qd_abs)),
            qd_norm=float(np.max(np.linalg.norm(qd, axis=1)) + half * np.linalg.norm(qdd_abs)),
            qdd_norm=float(np.max(np.linalg.norm(qdd, axis=1)) + half * np.linalg.norm(jerk)),
            q_min=np.min(q, axis=0) - half * qd_abs,
            q_max=np.max(q, axis=0) + half * qd_abs,
            qd_abs=qd_abs,
            qdd_abs=qdd_abs,
            jerk=jerk,
            spacing=h,
            jerk_guaranteed=guaranteed,
        )


def _per_joint(name: str, fields: dict[str, object]) -> dict[str, np.ndarray]:
    """Broadcast scalar fields to the common joint count; reject ragged or non-finite ones."""
    arrays = {}
    for key, value in fields.items():
        try:
            arr = np.atleast_1d(np.asarray(value, dtype=float)).reshape(-1)
        except (TypeError, ValueError):
            raise TrajectoryError(f"{name}: {key} = {value!r} is not a number or a list") from None
        if not np.all(np.isfinite(arr)):
            raise TrajectoryError(f"{name}: {key} has non-finite values")
        arrays[key] = arr
    sizes = [(k, a.size) for k, a in arrays.items() if a.size != 1]
    n = sizes[0][1] if sizes else 1
    for key, arr in arrays.items():
        if arr.size == 1:
            arrays[key] = np.full(n, arr[0])
        elif arr.size != n:
            raise TrajectoryError(
                f"{name}: {key} has {arr.size} values, expected {n} like {sizes[0][0]} "
                "(one per joint)"
            )
    return arrays


@functools.cache
def _ramp_constants() -> tuple[float, float, float]:
    """sup over u >= 0 of |d^k/du^k exp(-u^3)|, k = 1, 2, 3 (scale-free; raised by 0.1 %).

    Computed on first use (a 4e5-point table costs tens of ms, which ``import boundtrack``
    should not pay) and kept."""
    u = np.linspace(0.0, 4.0, 400_001)  # beyond u = 4 every term is below 1e-20
    ex = np.exp(-(u**3))
    d1 = 3 * u**2 * ex
    d2 = np.abs(9 * u**4 - 6 * u) * ex
    d3 = np.abs(-27 * u**6 + 54 * u**3 - 6) * ex
    return tuple(float(np.max(d)) * 1.001 for d in (d1, d2, d3))  # type: ignore[return-value]


#: f^(j)(u) / exp(-u^3) for f = exp(-u^3), j = 1..5, as (power, coefficient) pairs.
_RAMP_POLYS = (
    ((2, -3.0),),
    ((4, 9.0), (1, -6.0)),
    ((6, -27.0), (3, 54.0), (0, -6.0)),
    ((8, 81.0), (5, -324.0), (2, 180.0)),
    ((10, -243.0), (7, 1620.0), (4, -2160.0), (1, 360.0)),
)


class _RangeMax:
    """sup over [u0, u1] (u >= 0) of |f^(j)(u)|, j = 1..4, f = exp(-u^3), from a table on a
    grid of step 1e-4 on [0, 4.5] (a sparse table answers each interval in O(1)) plus step x
    sup |f^(j+1)| for the points between grid nodes; beyond 4.5 every |f^(j)| is < 1e-30."""

    STEP, END = 1e-4, 4.5

    def __init__(self) -> None:
        u = np.arange(0.0, self.END + self.STEP / 2, self.STEP)
        ex = np.exp(-(u**3))
        vals = [np.abs(sum(c * u**k for k, c in poly)) * ex for poly in _RAMP_POLYS]
        self.slope = [float(np.max(v)) * 1.001 for v in vals[1:]]  # sup |f^(j+1)|, j = 1..4
        self.levels = []
        for v in vals[:4]:
            table = [v]
            while 2 ** len(table) <= v.size:
                prev, k = table[-1], 2 ** (len(table) - 1)
                table.append(np.maximum(prev[:-k], prev[k:]))
            self.levels.append(table)

    def sup(self, j: int, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
        table = self.levels[j - 1]
        last = table[0].size - 1
        i0 = np.clip(np.floor(u0 / self.STEP).astype(int), 0, last)
        i1 = np.clip(np.ceil(u1 / self.STEP).astype(int), 0, last)
        k = np.floor(np.log2(np.maximum(i1 - i0 + 1, 1))).astype(int)
        out = np.empty(u0.shape)
        for level in np.unique(k):
            sel = k == level
            t = table[level]
            out[sel] = np.maximum(t[i0[sel]], t[i1[sel] - 2**level + 1])
        return out + self.STEP * self.slope[j - 1] + 1e-30


@functools.cache
def _ramp_range() -> _RangeMax:
    """The table of :class:`_RangeMax`, built on first use (not at import) and kept."""
    return _RangeMax()


def _sup_trig(w: np.ndarray, t0: np.ndarray, t1: np.ndarray, cosine: bool) -> np.ndarray:
    """sup over [t0, t1] of |sin(w t)| (or |cos(w t)|): 1 if a peak lies inside, else the
    larger end (|sin| has no other local maximum)."""
    shift = 0.0 if cosine else -0.5 * np.pi
    x0, x1 = w * t0 + shift, w * t1 + shift  # peaks of |sin(x - shift)| at x = m pi
    lo, hi = np.minimum(x0, x1), np.maximum(x0, x1)
    peak = np.ceil(lo / np.pi - 1e-12) * np.pi <= hi + 1e-12
    f = np.cos if cosine else np.sin
    ends = np.maximum(np.abs(f(w * t0)), np.abs(f(w * t1)))
    return np.where(peak, 1.0, np.minimum(ends * (1 + 1e-12) + 1e-15, 1.0))


#: Up to this many joints RampedSinusoid.evaluate works on Python floats (faster than numpy).
_SCALAR_PATH_MAX_DOF = 12


@dataclass(frozen=True)
class RampedSinusoid(Trajectory):
    """The paper's family: per joint, a ramped offset plus a ramped sinusoid.

        q_di(t) = (A_i + B_i sin(w_i t)) (1 - exp(-a_i t^3)) + c_i

    with A (``ramp``), B (``amplitude``), c (``offset``) [rad], w (``omega``) [rad/s], a
    (``rate``) [1/s^3]. The paper's q_d1 is A = 60 deg, B = 20 deg, w = 6, a = 3, c = 5 deg; q_d2 is
    A = 75 deg, B = 105 deg, w = 1.5, a = 2, c = 10 deg. It starts at c with zero velocity and
    acceleration.
    """

    offset: np.ndarray
    ramp: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    rate: np.ndarray

    def __post_init__(self) -> None:
        keys = ("offset", "ramp", "amplitude", "omega", "rate")
        arrays = _per_joint("ramped sinusoid", {k: getattr(self, k) for k in keys})
        for key, arr in arrays.items():
            object.__setattr__(self, key, arr)
        if np.any(self.rate <= 0):
            raise TrajectoryError("ramped sinusoid: rate a [1/s^3] must be > 0")
        object.__setattr__(self, "dof", self.offset.size)
        # per-joint constants as floats, for the scalar path of evaluate()
        object.__setattr__(self, "_joints", tuple(zip(*(getattr(self, k).tolist() for k in keys))))

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.dof > _SCALAR_PATH_MAX_DOF:
            return self._at(t)
        # The formulas of _at, joint by joint on Python floats: for a few joints this costs a
        # fraction of ~25 numpy calls on tiny arrays (it runs in every right-hand side and tick).
        t = float(t)
        t2 = t * t
        q, qd, qdd = [], [], []
        for c, b, amp, w, a in self._joints:
            ex = math.exp(-a * (t2 * t))
            s = 1.0 - ex
            s1 = 3.0 * a * t2 * ex
            s2 = (6.0 * a * t - 9.0 * (a * a) * (t2 * t2)) * ex  # a * a: inf, not OverflowError
            sn = math.sin(w * t)
            cs = math.cos(w * t)
            g = b + amp * sn
            g1 = amp * w * cs
            g2 = -amp * (w * w) * sn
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

    def jerk_bound(self) -> np.ndarray:
        """|q'''| <= |B| w^3 + 3 |B| w^2 |s'| + 3 |B| w |s''| + (|A| + |B|) |s'''| with
        sup |s^(k)| = a^(k/3) sup_u |d^k/du^k exp(-u^3)| (0 <= s <= 1)."""
        b, w, a = np.abs(self.amplitude), np.abs(self.omega), self.rate
        phi1, phi2, phi3 = _ramp_constants()
        return (b * w**3 + 3 * b * w**2 * a ** (1 / 3) * phi1 + 3 * b * w * a ** (2 / 3) * phi2
                + (np.abs(self.ramp) + b) * a * phi3)

    def jerk_many(self, t: np.ndarray) -> np.ndarray:
        """d^3 q_d / dt^3 = g''' s + 3 g'' s' + 3 g' s'' + g s''' (g = A + B sin(w t), s = 1 -
        exp(-a t^3)) [rad/s^3], rows per time."""
        t = np.asarray(t, dtype=float)[:, None]
        a, w, amp = self.rate, self.omega, self.amplitude
        ex = np.exp(-a * t**3)
        s = 1.0 - ex
        s1 = 3.0 * a * t**2 * ex
        s2 = (6.0 * a * t - 9.0 * a**2 * t**4) * ex
        s3 = (27.0 * a**3 * t**6 - 54.0 * a**2 * t**3 + 6.0 * a) * ex
        sn, cs = np.sin(w * t), np.cos(w * t)
        g = self.ramp + amp * sn
        return (-amp * w**3 * cs * s - 3.0 * amp * w**2 * sn * s1 + 3.0 * amp * w * cs * s2
                + g * s3)

    def derivative_bounds(self, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
        """q^(k) = sum_j C(k, j) g^(k-j) s^(j), each factor bounded over the interval: g^(m)
        through the sup of |sin| or |cos| of w t there (exact), s = 1 - exp(-a t^3) by
        1 - exp(-a t1^3) and s^(j) = -a^(j/3) f^(j)(a^(1/3) t) (f = exp(-u^3)) by a table of
        |f^(j)|: the ramp's derivatives vanish after a few seconds instead of keeping their
        peak, and near the peak they are not overestimated."""
        t0 = np.asarray(t0, dtype=float)[:, None] * np.ones(self.dof)
        t1 = np.asarray(t1, dtype=float)[:, None] * np.ones(self.dof)
        a, w, b = self.rate, np.abs(self.omega), np.abs(self.amplitude)
        c3 = a ** (1.0 / 3.0)
        table = _ramp_range()
        s = [1.0 - np.exp(-a * t1**3)]
        for j in range(1, 5):
            s.append(a ** (j / 3.0) * table.sup(j, c3 * t0, c3 * t1))
        g = [np.abs(self.ramp) + b * _sup_trig(w, t0, t1, cosine=False)]
        for m in range(1, 5):
            g.append(b * w**m * _sup_trig(w, t0, t1, cosine=m % 2 == 1))
        out = [sum(math.comb(k, j) * g[k - j] * s[j] for j in range(k + 1)) for k in (2, 3, 4)]
        return np.stack(out, axis=1) * (1 + 1e-12)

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


@dataclass(frozen=True)
class PaperTrajectory(RampedSinusoid):
    """The paper's q_d1, q_d2 (:func:`paper_trajectory`): a :class:`RampedSinusoid` that
    describes itself as an experiment file asks for it, ``type = "paper"`` (written back, it
    reads back to the same trajectory), and prints as the paper's ramped sinusoid."""

    def describe(self) -> dict[str, object]:
        return {"type": "paper", "source": PAPER_SOURCE}

    def title(self) -> str:
        return "paper (a ramped sinusoid: the paper's q_d1, q_d2)"


#: Where the paper's trajectory comes from, and what it is (its :meth:`describe`).
PAPER_SOURCE = ("Liu & Zhu (2009), section 'Simulation example and comparisons': q_d1, q_d2, a "
                "ramped_sinusoid with offset = [5, 10] deg, ramp = [60, 75] deg, amplitude = "
                "[20, 105] deg, omega = [6, 1.5] rad/s, rate = [3, 2] 1/s^3")


def paper_trajectory() -> PaperTrajectory:
    """q_d1, q_d2 of the paper's simulation study (section "Simulation example and comparisons")."""
    d = np.deg2rad
    return PaperTrajectory(
        offset=d([5.0, 10.0]),
        ramp=d([60.0, 75.0]),
        amplitude=d([20.0, 105.0]),
        omega=np.array([6.0, 1.5]),
        rate=np.array([3.0, 2.0]),
    )


@dataclass(frozen=True)
class Sinusoid(Trajectory):
    """Per joint q_di(t) = c_i + A_i sin(w_i t + phi_i): ``center``, ``amplitude`` [rad],
    ``omega`` [rad/s], ``phase`` [rad]."""

    center: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray = 0.0  # type: ignore[assignment]

    def __post_init__(self) -> None:
        keys = ("center", "amplitude", "omega", "phase")
        for key, arr in _per_joint("sinusoid", {k: getattr(self, k) for k in keys}).items():
            object.__setattr__(self, key, arr)
        object.__setattr__(self, "dof", self.center.size)

    def _at(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = self.omega * t + self.phase
        sn, cs = np.sin(arg), np.cos(arg)
        a, w = self.amplitude, self.omega
        return self.center + a * sn, a * w * cs, -a * w**2 * sn

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._at(t)

    def evaluate_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._at(np.asarray(t, dtype=float)[:, None])

    def jerk_bound(self) -> np.ndarray:
        """|A| w^3 (exact)."""
        return np.abs(self.amplitude) * np.abs(self.omega) ** 3

    def jerk_many(self, t: np.ndarray) -> np.ndarray:
        """-A w^3 cos(w t + phi) [rad/s^3], rows per time."""
        arg = self.omega * np.asarray(t, dtype=float)[:, None] + self.phase
        return -self.amplitude * self.omega**3 * np.cos(arg)

    def derivative_bounds(self, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
        """|A| w^k, k = 2, 3, 4 (exact over any interval long enough; valid on all)."""
        k = np.arange(2, 5)[:, None]
        one = np.abs(self.amplitude) * np.abs(self.omega) ** k
        return np.broadcast_to(one, (np.asarray(t0).size, 3, self.dof)).copy()

    def describe(self) -> dict[str, object]:
        return {
            "type": "sinusoid",
            "center": self.center.tolist(),
            "amplitude": self.amplitude.tolist(),
            "omega": self.omega.tolist(),
            "phase": self.phase.tolist(),
            "units": {"center": "rad", "amplitude": "rad", "omega": "rad/s", "phase": "rad"},
        }


def _waypoints(name: str, times: object, points: object) -> tuple[np.ndarray, np.ndarray]:
    try:
        t = np.asarray(times, dtype=float).reshape(-1)
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name}: times and waypoints must be numbers") from None
    if p.ndim == 1:
        p = p[:, None]
    if p.ndim != 2 or p.shape[0] != t.size:
        raise TrajectoryError(
            f"{name}: {t.size} times but {p.shape[0] if p.ndim else 0} waypoints; give one "
            "waypoint (a list of joint values [rad]) per time [s]"
        )
    if t.size < 2:
        raise TrajectoryError(f"{name}: at least two waypoints are needed, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise TrajectoryError(f"{name}: times and waypoints must be finite")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0])
        raise TrajectoryError(
            f"{name}: times must increase strictly; waypoint {k + 2} (t = {t[k + 1]:g} s) does not "
            f"come after waypoint {k + 1} (t = {t[k]:g} s)"
        )
    return t, p


@dataclass(frozen=True)
class MinimumJerk(Trajectory):
    """Minimum-jerk point-to-point motion through waypoints: a rest-to-rest quintic per segment.

    Between waypoints p_k at t_k and p_k+1 at t_k+1 (T = t_k+1 - t_k, tau = (t - t_k) / T),
    q_d = p_k + (p_k+1 - p_k) (10 tau^3 - 15 tau^4 + 6 tau^5), which starts and stops with zero
    velocity and acceleration. ``times`` [s] (K,), ``waypoints`` [rad] (K, dof).
    """

    times: np.ndarray
    waypoints: np.ndarray

    def __post_init__(self) -> None:
        t, p = _waypoints("minimum-jerk", self.times, self.waypoints)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "waypoints", p)
        object.__setattr__(self, "dof", p.shape[1])

    def _at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tk = self.times
        tc = np.clip(t, tk[0], tk[-1])
        k = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, tk.size - 2)
        T = (tk[k + 1] - tk[k])[:, None]
        tau = ((tc - tk[k])[:, None]) / T
        d = self.waypoints[k + 1] - self.waypoints[k]
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        s1 = 30 * tau**2 * (1 - tau) ** 2 / T
        s2 = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        return self.waypoints[k] + d * s, d * s1, d * s2

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, v, a = self._at(np.array([float(t)]))
        return q[0], v[0], a[0]

    def evaluate_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._at(np.asarray(t, dtype=float).reshape(-1))

    def jerk_bound(self) -> np.ndarray:
        """max over segments of 60 |dp| / T^3 (s''' peaks at 60 at both ends; exact)."""
        T = np.diff(self.times)[:, None]
        return np.max(60.0 * np.abs(np.diff(self.waypoints, axis=0)) / T**3, axis=0)

    def describe(self) -> dict[str, object]:
        return {
            "type": "minimum_jerk",
            "times": self.times.tolist(),
            "waypoints": self.waypoints.tolist(),
            "units": {"times": "s", "waypoints": "rad"},
        }


class SplineTrajectory(Trajectory):
    """A quintic spline through waypoints, twice continuously differentiable (C^4 inside).

    It interpolates ``points`` [rad] (K, dof) at ``times`` [s] with zero velocity and
    acceleration at the first and last time (SciPy ``make_interp_spline``, k = 5), and holds the
    end points outside them, so q_d, q̇d and q̈d are continuous everywhere.
    """

    def __init__(self, times: object, points: object, *, source: str = "",
                 joint_names: Sequence[str] | None = None) -> None:
        t, p = _waypoints("spline", times, points)
        self.times, self.points = t, p
        self.dof = p.shape[1]
        self.source = source
        self.joint_names = list(joint_names) if joint_names is not None else None
        if self.joint_names is not None and len(self.joint_names) != self.dof:
            raise TrajectoryError(
                f"{source or 'spline'}: {len(self.joint_names)} joint names "
                f"({', '.join(map(str, self.joint_names))}) for waypoints of {self.dof} joints; "
                "give one name per column")
        zero = np.zeros(self.dof)
        bc = ([(1, zero), (2, zero)], [(1, zero), (2, zero)])
        from scipy.interpolate import make_interp_spline  # 0.2-0.6 s: only when a spline is built

        name = source or "spline"
        with np.errstate(all="ignore"):  # overflow is said below, in words
            try:
                self._spline = make_interp_spline(t, p, k=5, bc_type=bc)
                finite = bool(np.all(np.isfinite(self._spline.c)))
            except (np.linalg.LinAlgError, ValueError):
                finite = False
        if not finite:
            raise TrajectoryError(
                f"{name}: no spline can be computed through these waypoints (times up to "
                f"{t[-1]:.4g} s, values up to {np.max(np.abs(p)):.4g}): its coefficients "
                "overflow; give times in s and positions in rad or m of sizes an arm can reach"
            )
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)

    def evaluate_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tt = np.asarray(t, dtype=float).reshape(-1)
        inside = ((tt >= self.times[0]) & (tt <= self.times[-1]))[:, None]
        tc = np.clip(tt, self.times[0], self.times[-1])
        return (self._spline(tc), np.where(inside, self._d1(tc), 0.0),
                np.where(inside, self._d2(tc), 0.0))

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, v, a = self.evaluate_many(np.array([float(t)]))
        return q[0], v[0], a[0]

    def jerk_bound(self) -> np.ndarray:
        """Largest |B-spline coefficient| of the third derivative: a spline lies in the convex
        hull of its coefficients, so this bounds |q'''| everywhere."""
        return np.max(np.abs(self._spline.derivative(3).c), axis=0)

    def describe(self) -> dict[str, object]:
        return {
            "type": "spline",
            "source": self.source,
            "times": self.times.tolist(),
            "points": self.points.tolist(),
            "joint_names": self.joint_names,
            "units": {"times": "s", "points": "rad"},
        }


_TIME_HEADERS = {"t", "time", "t [s]", "time [s]"}


def spline_from_csv(
    path: str | os.PathLike[str],
    joint_names: Sequence[str] | None = None,
    unit: str = "rad",
    joint_units: Sequence[str] | None = None,
) -> SplineTrajectory:
    """A :class:`SplineTrajectory` through the waypoints of a CSV file.

    Format: UTF-8 text (a leading byte-order mark is allowed), a header ``t,<joint>,<joint>,...``
    then one row per waypoint, time [s] first; lines starting with ``#`` are comments. A column
    header may end with ``[rad]`` or ``[deg]``, which overrides ``unit`` for that column. With
    ``joint_names`` (a robot's), the columns must be exactly those joints, in any order; without,
    they are taken in order. ``joint_units`` (a robot's position units, "rad" or "m", in the
    order of ``joint_names``): ``unit`` applies to the revolute joints only, a prismatic joint's
    column is in m, and a [rad] or [deg] suffix on it is refused.
    """
    p = existing_file(path, ConfigError, missing="no such CSV file", kind="a CSV file",
                      give="give the path of a CSV file of waypoints")
    if unit not in ("rad", "deg"):
        raise ConfigError(f"{p}: unit {unit!r} is unknown; use 'rad' or 'deg'")
    header, rows, lines = _csv_waypoints(p)
    data = np.array(rows)
    for k in np.flatnonzero(np.diff(data[:, 0]) <= 0):
        raise ConfigError(
            f"{p}: line {lines[k + 1]}: time {data[k + 1, 0]:g} s does not come after "
            f"{data[k, 0]:g} s; times must increase"
        )
    names, scale = _csv_columns(p, header, unit)
    if joint_names is not None and joint_units is not None:
        scale = _linear_columns(p, header, names, scale, dict(zip(joint_names, joint_units)))
    values = data[:, 1:] * np.array(scale)
    if joint_names is not None:
        values, names = _in_joint_order(p, names, values, list(joint_names))
    if len(rows) < 2:
        raise ConfigError(f"{p}: a spline needs at least two waypoints, got {len(rows)}")
    return SplineTrajectory(data[:, 0], values, source=str(p), joint_names=names)


def _csv_waypoints(p: Path) -> tuple[list[str], list[list[float]], list[int]]:
    """(header, rows of finite numbers, the line number of each row) of a waypoint CSV file."""
    header: list[str] | None = None
    rows: list[list[float]] = []
    lines: list[int] = []
    try:  # utf-8-sig: a byte-order mark (spreadsheets write one) is dropped, not read as text
        text = p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{p}: not UTF-8 text (byte {exc.start}); save the CSV file as UTF-8 text"
        ) from None
    # newline="": the csv module sees the line ends as written (as open(..., newline="") gives)
    for lineno, row in enumerate(csv.reader(io.StringIO(text, newline="")), start=1):
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in row]
        if header is None:
            header = cells
            if header[0].lower() not in _TIME_HEADERS:
                raise ConfigError(
                    f"{p}: line {lineno}: the first column must be the time 't' [s], "
                    f"got {header[0]!r}"
                )
            continue
        rows.append(_csv_numbers(p, lineno, header, cells))
        lines.append(lineno)
    if header is None or not rows:
        raise ConfigError(f"{p}: no header and data rows; expected 't,<joint>,...' then numbers")
    return header, rows, lines


def _csv_numbers(p: Path, lineno: int, header: list[str], cells: list[str]) -> list[float]:
    """The finite numbers of one data row, one per header column."""
    if len(cells) != len(header):
        raise ConfigError(
            f"{p}: line {lineno}: {len(cells)} values but the header has {len(header)} columns"
        )
    vals = []
    for col, c in zip(header, cells):
        try:
            x = float(c)
        except ValueError:
            raise ConfigError(
                f"{p}: line {lineno}, column {col!r}: {c!r} is not a number"
            ) from None
        if not math.isfinite(x):
            raise ConfigError(f"{p}: line {lineno}, column {col!r}: {c!r} is not finite")
        vals.append(x)
    return vals


def _csv_columns(p: Path, header: list[str], unit: str) -> tuple[list[str], list[float]]:
    """(joint name, factor to SI) of each column after the time: a ``[rad]`` or ``[deg]`` suffix
    overrides ``unit``; joint names must be unique."""
    names: list[str] = []
    scale = []
    for col in header[1:]:
        base, col_unit = col, unit
        for u in ("rad", "deg"):
            if col.endswith(f"[{u}]"):
                base, col_unit = col[: -len(u) - 2].strip(), u
        if base == col and col.endswith("]") and "[" in col:
            raise ConfigError(
                f"{p}: column {col!r}: unit [{col[col.rindex('[') + 1 : -1]}] is unknown; "
                "write [rad] or [deg], or no unit for SI values (rad, or m for a prismatic joint)"
            )
        names.append(base)
        scale.append(np.pi / 180.0 if col_unit == "deg" else 1.0)
    if not names:
        raise ConfigError(f"{p}: no joint columns after the time column; expected 't,<joint>,...'")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{p}: joint(s) {', '.join(dup)} appear in more than one column")
    return names, scale


def _linear_columns(p: Path, header: list[str], names: list[str], scale: list[float],
                    units: dict[str, str]) -> list[float]:
    """``scale`` with the prismatic joints' columns in m: a file-wide unit of degrees is for
    angles, and an angle suffix on a prismatic joint's column is refused."""
    out = list(scale)
    for k, (col, name) in enumerate(zip(header[1:], names)):
        if units.get(name) != "m":
            continue
        if col != name:  # a [rad] or [deg] suffix
            raise ConfigError(f"{p}: column {col!r}: joint {name!r} is prismatic, its positions "
                              f"are in m; write the column {name!r} without an angle unit")
        out[k] = 1.0
    return out


def _in_joint_order(
    p: Path, names: list[str], values: np.ndarray, joints: list[str]
) -> tuple[np.ndarray, list[str]]:
    """The columns reordered to the robot's ``joints``, which they must be exactly."""
    unknown = [n for n in names if n not in joints]
    if unknown:
        guesses = [(n, closest(n, [j for j in joints if j not in names])) for n in unknown]
        hint = "".join(f"; did you mean {g!r} for {n!r}?" for n, g in guesses if g)
        raise ConfigError(
            f"{p}: column(s) {', '.join(unknown)} are not joints of the robot{hint}; joints: "
            f"{', '.join(joints)}"
        )
    missing = [j for j in joints if j not in names]
    if missing:
        raise ConfigError(f"{p}: no column for joint(s) {', '.join(missing)}")
    return values[:, [names.index(j) for j in joints]], joints


def check_dof(trajectory: Trajectory, robot: Robot) -> None:
    """The trajectory must have one coordinate per joint of the robot (:class:`InputError`)."""
    if trajectory.dof != robot.nv:
        raise InputError(
            f"the trajectory has {trajectory.dof} joints, robot {robot.name} has {robot.nv}"
        )


def check_limits(
    robot: Robot, trajectory: Trajectory, duration: float, spacing: float | None = None
) -> None:
    """Raise :class:`TrajectoryError` unless q_d stays inside the robot's position limits and
    |q̇d| inside its velocity limits on [0, ``duration``], naming the joint and the fix.

    The check is the trajectory's guaranteed bounds (:meth:`Trajectory.bounds`: grid maxima plus
    spacing/2 times a bound of the next derivative), so a check that passes holds at every t,
    not only on the grid: a 1 kHz sinusoid whose samples on a 1 ms grid look still is refused.
    """
    if trajectory.dof != robot.nv:
        raise TrajectoryError(
            f"the trajectory has {trajectory.dof} joints, robot {robot.name} has {robot.nv} "
            f"({', '.join(robot.joint_names)})"
        )
    t = time_grid(duration, spacing)
    with np.errstate(all="ignore"):  # values that overflow are refused below, in words
        b = trajectory.bounds(duration, spacing)
        q, qd, qdd = trajectory.evaluate_many(t)
    units = robot.position_units
    problems = []
    for i, j in enumerate(robot.joint_names):
        lo, hi, vmax, u = robot.lower[i], robot.upper[i], robot.velocity_limit[i], units[i]
        broken = np.flatnonzero(~(np.isfinite(q[:, i]) & np.isfinite(qd[:, i])
                                  & np.isfinite(qdd[:, i])))
        if broken.size:  # NaN compares false to every limit: said before the limits
            k = int(broken[0])
            problems.append(f"joint {j!r}: the trajectory is not finite at t = {t[k]:.4g} s "
                            f"(q_d = {q[k, i]:.4g} {u}, q̇d = {qd[k, i]:.4g} {u}/s, q̈d = "
                            f"{qdd[k, i]:.4g} {u}/s^2); check its parameters (values too large "
                            "overflow to inf or NaN)")
            continue
        out = np.flatnonzero((q[:, i] < lo) | (q[:, i] > hi))
        if out.size:
            k = int(out[0])
            problems.append(f"joint {j!r} leaves its position limits [{lo:.4g}, {hi:.4g}] {u} at "
                            f"t = {t[k]:.4g} s (q_d = {q[k, i]:.4g} {u})")
        elif b.q_min[i] < lo or b.q_max[i] > hi:
            problems.append(
                f"joint {j!r}: q_d may leave its position limits [{lo:.4g}, {hi:.4g}] {u} between "
                f"grid times: its bound is [{b.q_min[i]:.4g}, {b.q_max[i]:.4g}] {u}")
        fast = np.flatnonzero(np.abs(qd[:, i]) > vmax)
        if fast.size:
            k = int(fast[0])
            problems.append(f"joint {j!r} exceeds its velocity limit {vmax:.4g} {u}/s at t = "
                            f"{t[k]:.4g} s (|q̇d| = {abs(qd[k, i]):.4g} {u}/s)")
        elif b.qd_abs[i] > vmax:
            problems.append(
                f"joint {j!r}: |q̇d| may exceed its velocity limit {vmax:.4g} {u}/s between grid "
                f"times: its bound is {b.qd_abs[i]:.4g} {u}/s")
    if problems:
        how = "" if b.jerk_guaranteed else " (bounds estimated: this trajectory has no jerk bound)"
        raise TrajectoryError(
            "\n".join(problems) + f"\nslow the trajectory down or move it inside the limits{how}"
        )


def _ramped(**kw: object) -> RampedSinusoid:
    """A :class:`RampedSinusoid` with offset and ramp 0 and rate 3 1/s^3 unless given."""
    return RampedSinusoid(**{"offset": 0.0, "ramp": 0.0, "rate": 3.0, **kw})  # type: ignore[arg-type]


class TrajectoryFamily(NamedTuple):
    """How a family is built by name: its constructor and the parameters it takes (SI)."""

    build: Callable[..., Trajectory]
    required: tuple[str, ...]
    optional: tuple[str, ...] = ()


def _check_family(name: str, family: TrajectoryFamily) -> None:
    if not (isinstance(family, TrajectoryFamily) and callable(family.build)):
        raise TrajectoryError(
            f"trajectory type {name!r}: register a TrajectoryFamily(build, required, optional)"
        )


#: Trajectory families by name (see :func:`make_trajectory`).
TRAJECTORIES: Registry[TrajectoryFamily] = Registry(
    "trajectory type",
    (
        ("paper", TrajectoryFamily(lambda **_: paper_trajectory(), ())),
        (
            "ramped_sinusoid",
            TrajectoryFamily(_ramped, ("amplitude", "omega"), ("offset", "ramp", "rate")),
        ),
        ("sinusoid", TrajectoryFamily(Sinusoid, ("center", "amplitude", "omega"), ("phase",))),
        ("minimum_jerk", TrajectoryFamily(MinimumJerk, ("times", "waypoints"))),
        ("spline", TrajectoryFamily(SplineTrajectory, ("times", "points"))),
    ),
    check=_check_family,
)


def make_trajectory(kind: str, **params: object) -> Trajectory:
    """A trajectory of family ``kind`` (see :data:`TRAJECTORIES`) from its parameters (SI)."""
    ctor, required, optional = TRAJECTORIES.get(kind)
    check_keys(params, required + optional, f"trajectory {kind!r}", noun="parameter",
               error=TrajectoryError)
    missing = [k for k in required if k not in params]
    if missing:
        raise TrajectoryError(f"trajectory {kind!r}: missing parameter(s) {', '.join(missing)}")
    return ctor(**params)
