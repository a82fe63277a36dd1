"""What a run will allocate, checked before it allocates it.

A run keeps 7 arrays of (samples, n) float64 (q, v, q_d, q̇d, e, xi, tau) plus its times; a
duration or a rate mistyped by a few orders of magnitude would ask for terabytes. The drivers call
:func:`check_samples` first and refuse such a run with the largest duration that fits.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .._checks import check_number
from ..errors import InputError

if TYPE_CHECKING:
    from ..model.robot import Robot

#: Largest history one run (or one batch) may record [bytes].
MAX_RUN_BYTES = 4 * 2**30
#: Arrays of (samples, n) float64 a run records, and the times.
ARRAYS_PER_RUN = 7


def run_bytes(samples: float, n: int, members: int = 1) -> float:
    """Bytes of the recorded history of ``members`` runs of ``samples`` samples, ``n`` joints."""
    return float(members) * float(samples) * (ARRAYS_PER_RUN * n + 1) * 8.0


def check_samples(duration: float, rate: float, n: int, *, what: str = "control",
                  members: int = 1) -> int:
    """The number of samples (duration x rate + 1) of a run, refused when it would not fit.

    ``duration`` [s], ``rate`` [Hz] (the ``what`` rate, for the message), ``n`` joints."""
    samples = duration * rate + 1.0
    a_rate = f"{'an' if what[:1] in 'aeiou' else 'a'} {what} rate"  # "an output rate"
    if duration * rate < 1.0 - 1e-9:
        raise InputError(
            f"a run of {duration:g} s with {a_rate} of {rate:g} Hz is shorter than one period "
            f"({1.0 / rate:g} s) and would record nothing of the tracking: give a duration of at "
            f"least {1.0 / rate:g} s or {a_rate} of at least {1.0 / duration:g} Hz"
        )
    need = run_bytes(samples, n, members)
    if need > MAX_RUN_BYTES:
        fits = (MAX_RUN_BYTES / run_bytes(1.0, n, members) - 1.0) / rate
        many = f"{members} members x " if members > 1 else ""
        raise InputError(
            f"a run of {duration:g} s with {a_rate} of {rate:g} Hz records {many}"
            f"{samples:.3g} samples x {n} joints, {need / 2**30:.3g} GiB (at most "
            f"{MAX_RUN_BYTES / 2**30:g} GiB); the largest duration that fits at this rate is "
            f"{fits:.3g} s: shorten the duration or lower the rate"
        )
    return int(samples)


def check_max_velocity(max_velocity: float) -> float:
    """A run's divergence threshold ``max_velocity`` > 0 [rad/s] (inf: no speed limit), as a
    float: a NaN one switched the check off without a word (every comparison with it is
    false), and 0 stopped every run at its first step."""
    if max_velocity != math.inf:
        check_number(max_velocity, "max_velocity", "rad/s", lower=0.0, strict=True)
    return float(max_velocity)


def diverged(t: float, v: np.ndarray, max_velocity: float, robot: Robot) -> str:
    """What a run stopped for a speed above ``max_velocity`` [rad/s, m/s on a prismatic joint]
    says: when, and the fastest of ``robot``'s joints with its speed ``v`` (n,)."""
    i = int(np.argmax(np.abs(v)))
    unit = robot.velocity_units[i]
    return (f"the run diverged at t = {t:.6g} s: joint {robot.joint_names[i]!r} reached "
            f"{abs(float(v[i])):.4g} {unit} (> max_velocity = {max_velocity:g} {unit})")
