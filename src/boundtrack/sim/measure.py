"""What the controller reads of q: an encoder's noise and quantization, for one or B members.

:class:`Encoder` maps the true joint angles of one member to its reading; :class:`Readings` applies
each member's measurement to the rows of a batch with the same operations, so a member read in a
batch reads exactly what it reads alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import BoundtrackError, InputError, SimulationError


def read(measure: Callable[[np.ndarray], np.ndarray], q: np.ndarray,
         joint_names: Sequence[str] | None = None, who: str = "") -> np.ndarray:
    """``measure(q)``, the reading of a user's measurement, checked: an InputError for a result
    that is not one float per joint (None, another shape or type), a SimulationError for a
    non-finite reading or an exception the function raised (the run ends there, its data
    kept), each naming the function (after ``who``: "batch member 3", say)."""
    what = (f"{who}: " if who else "") + (
        f"the measurement {getattr(measure, '__name__', type(measure).__name__)}")
    try:
        y = measure(q)
    except (BoundtrackError, KeyboardInterrupt):
        raise
    except Exception as exc:
        raise SimulationError(f"{what} raised {type(exc).__name__}: {exc}") from exc
    try:
        out = None if y is None else np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        out = None
    if out is None or out.shape != np.shape(q):
        got = ("None (no return statement?)" if y is None else f"a {type(y).__name__}"
               if out is None else "a scalar" if out.ndim == 0 else
               f"an array of shape {out.shape}")
        raise InputError(f"{what} returned {got}; it must return the measured joint positions "
                         f"[rad or m], an array of shape {np.shape(q)} like q")
    if not np.all(np.isfinite(out)):
        j = int(np.flatnonzero(~np.isfinite(out))[0])
        joint = repr(joint_names[j]) if joint_names is not None else str(j + 1)
        raise SimulationError(f"{what} returned a non-finite reading, {out[j]} on joint {joint}, "
                              f"for q = {np.array2string(np.asarray(q), precision=4)}")
    return out


class Encoder:
    """The controller's reading of q: Gaussian noise, then quantized to 2 pi / counts [rad].

    A rotary encoder's counts per revolution and a noise in rad are angles: ``angles`` (a
    robot's ``revolute``, one bool per joint) limits both to those joints, a prismatic joint
    (in m) being read exactly; None reads every joint so."""

    def __init__(self, counts: int = 0, noise: float = 0.0, seed: tuple[int, ...] = (0,),
                 angles: np.ndarray | None = None) -> None:
        self.step = 2.0 * math.pi / counts if counts > 0 else 0.0
        self.noise = float(noise)
        self.seed = tuple(seed)
        self.rng = np.random.default_rng(list(self.seed))
        self.angles = None if angles is None or np.all(angles) else np.asarray(angles, dtype=bool)

    @property
    def exact(self) -> bool:
        return self.step == 0.0 and self.noise == 0.0

    def reset(self) -> None:
        """Restart the noise sequence (the same member reads the same noise every run)."""
        self.rng = np.random.default_rng(list(self.seed))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Measured joint angles [rad] for the true ones ``q`` [rad]."""
        y = q
        if self.noise > 0.0:
            y = y + self.on_angles(self.rng.normal(0.0, self.noise, np.shape(q)))
        if self.step > 0.0:
            y = self.quantize(y)
        return y

    def on_angles(self, dy: np.ndarray) -> np.ndarray:
        """A reading's change on the angle joints only (0 on the prismatic ones)."""
        return dy if self.angles is None else dy * self.angles

    def quantize(self, y: np.ndarray) -> np.ndarray:
        """``y`` (one reading, or rows of them) to the encoder's step, on its angle joints."""
        return quantize(y, self.step, self.angles)


def quantize(y: np.ndarray, step: float | np.ndarray, angles: np.ndarray | None) -> np.ndarray:
    """Readings ``y`` rounded to ``step`` [rad] (a row's, broadcast), on the joints where
    ``angles`` is true (every joint when None); the others kept as they are."""
    steps = np.round(y / step) * step
    return steps if angles is None else np.where(angles, steps, y)


class Readings:
    """The readings of B members' joint angles (B, n): each member's measurement on its row.

    ``measures[i]`` is None (q read exactly), an :class:`Encoder` (noise drawn from its own
    generator, then quantized, vectorized over the members that quantize) or any callable q -> y,
    whose result is checked (:func:`read`).
    """

    def __init__(self, measures: Sequence[Callable[[np.ndarray], np.ndarray] | None],
                 joint_names: Sequence[str] | None = None, ids: Sequence[int] | None = None
                 ) -> None:
        self.measures = list(measures)
        #: For messages: the joints, and each row's member index as the user gave it.
        self.joint_names = joint_names
        self.ids = list(range(len(self.measures))) if ids is None else list(ids)
        enc = [i for i, m in enumerate(self.measures) if isinstance(m, Encoder)]
        self.noisy = [i for i in enc if self.measures[i].noise > 0.0]
        self.quantized = np.array([i for i in enc if self.measures[i].step > 0.0], dtype=int)
        self.step = np.array([[self.measures[i].step] for i in self.quantized], dtype=float)
        # the quantized rows' angle joints, where an encoder reads some joints exactly
        angles = [self.measures[i].angles for i in self.quantized]
        n = next((a.size for a in angles if a is not None), 0)
        self.angles = None if not n else np.array(
            [np.ones(n, dtype=bool) if a is None else a for a in angles])
        self.other = [i for i, m in enumerate(self.measures)
                      if m is not None and not isinstance(m, Encoder)]
        self.exact = not (self.noisy or self.quantized.size or self.other)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """The readings [rad] of the true angles ``q`` (B, n) [rad] (``q`` itself when exact)."""
        if self.exact:
            return q
        y = q.copy()
        for i in self.noisy:
            enc = self.measures[i]
            y[i] = q[i] + enc.on_angles(enc.rng.normal(0.0, enc.noise, q.shape[1]))
        if self.quantized.size:
            rows = self.quantized  # every quantizing member's row at once
            y[rows] = quantize(y[rows], self.step, self.angles)
        for i in self.other:
            y[i] = read(self.measures[i], q[i], self.joint_names,
                        f"batch member {self.ids[i]}" if len(self.measures) > 1 else "")
        return y
