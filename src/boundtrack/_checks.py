"""Input checks shared by the simulators (continuous time, sampled data, batched)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError

if TYPE_CHECKING:
    from .control.trajectories import Trajectory
    from .model.robot import Robot


def check_duration(duration: float) -> None:
    """A simulated duration must be a positive number of seconds."""
    if not (np.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")


def check_rate(rate: float, what: str = "control") -> None:
    """A ``what`` rate (control, output) must be a positive number [Hz]."""
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"{what} rate must be a positive number [Hz], got {rate!r}")


def check_substeps(substeps: int) -> int:
    """RK4 steps per control period: a whole number >= 1, returned as an int."""
    if int(substeps) != substeps or substeps < 1:
        raise InputError(f"substeps must be a whole number >= 1, got {substeps!r}")
    return int(substeps)


def check_dof(trajectory: Trajectory, robot: Robot) -> None:
    """The trajectory must have one coordinate per joint of the robot."""
    if trajectory.dof != robot.nv:
        raise InputError(
            f"the trajectory has {trajectory.dof} joints, robot {robot.name} has {robot.nv}"
        )


def initial_vector(value: object, n: int, what: str, unit: str) -> np.ndarray:
    """An initial state ``what`` [``unit``] as n floats: ``None`` is zeros, a scalar is repeated."""
    if value is None:
        return np.zeros(n)
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be {n} finite numbers [{unit}], got {value!r}")
    return arr
