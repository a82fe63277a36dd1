"""The simulators by name (an experiment's ``mode``): one registry, one call shape.

``SIMULATORS.get(mode).run(controller, trajectory, duration, setting)`` runs an experiment in
continuous time (:func:`~boundtrack.sim.continuous.simulate`) or as sampled-data control
(:func:`~boundtrack.sim.sampled.simulate_sampled`), from one :class:`Setting` of what an
experiment chooses; an unknown mode lists the known ones and suggests the closest.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..control.law import TrackingController
from ..control.trajectories import Trajectory
from ..registry import Registry
from .continuous import simulate
from .run import Run
from .sampled import simulate_sampled


@dataclass(frozen=True)
class Setting:
    """What a run is started with, besides the controller, trajectory and duration."""

    q0: np.ndarray | None = None  # [rad or m]
    v0: np.ndarray | None = None  # [rad/s or m/s]
    filter_init: str | np.ndarray = "zero"
    clip: bool = False
    rate: float = 1000.0  # control rate [Hz] (sampled)
    substeps: int = 1  # RK4 steps per control period (sampled)
    output_rate: float = 1000.0  # output grid [Hz] (continuous)
    metadata: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class SimulatorSpec:
    """A simulator: how it runs a :class:`Setting`, and what it is."""

    run: Callable[..., Run]
    description: str


def _sampled(ctrl: TrackingController, traj: Trajectory, duration: float, s: Setting,
             progress: Callable[[float], None] | None = None) -> Run:
    return simulate_sampled(ctrl, traj, duration, rate=s.rate, substeps=s.substeps, q0=s.q0,
                            v0=s.v0, filter_init=s.filter_init, clip=s.clip, progress=progress,
                            metadata=s.metadata)


def _continuous(ctrl: TrackingController, traj: Trajectory, duration: float, s: Setting,
                progress: Callable[[float], None] | None = None) -> Run:
    return simulate(ctrl, traj, duration, q0=s.q0, v0=s.v0, filter_init=s.filter_init,
                    clip=s.clip, rate=s.output_rate, progress=progress, metadata=s.metadata)


SIMULATORS: Registry[SimulatorSpec] = Registry("simulation mode", (
    ("sampled", SimulatorSpec(_sampled, "fixed-rate control with zero-order hold, RK4 plant")),
    ("continuous", SimulatorSpec(_continuous, "continuous time, LSODA")),
))
