"""boundtrack: bounded-input trajectory tracking for robot arms (Liu & Zhu 2009, Eq. (14)).

The names below load with the module that defines them, on first use (PEP 562): ``import
boundtrack`` itself reads no URDF parser, integrator or plotting library, so a command or a
script pays only for what it uses. ``boundtrack.viewer`` (meshcat, tornado) and the other
subpackages load the same way.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from ._version import __version__

#: Public name -> the module (relative to boundtrack) that defines it.
_EXPORTS: dict[str, str] = {
    **dict.fromkeys(("Certificate", "certify", "design_gains"), ".analysis.certificate"),
    "LinearFilter": ".control.filter",
    **dict.fromkeys(("CONTROLLERS", "Gains", "TrackingController", "make_controller"),
                    ".control.law"),
    **dict.fromkeys(("SATURATIONS", "Saturation", "get_saturation", "register_saturation"),
                    ".control.saturation"),
    **dict.fromkeys(("MinimumJerk", "RampedSinusoid", "Sinusoid", "SplineTrajectory",
                     "Trajectory", "check_limits", "paper_trajectory", "spline_from_csv"),
                    ".control.trajectories"),
    **dict.fromkeys(("BoundtrackError", "CheckFailed", "ConfigError", "GainError", "InputError",
                     "ModelError", "SimulationError", "TrajectoryError", "UnknownNameError"),
                    ".errors"),
    **dict.fromkeys(("Experiment", "default_experiment", "load_experiment"),
                    ".experiment.config"),
    "load_robot": ".model.catalog",
    "load_urdf": ".model.load",
    **dict.fromkeys(("Robot", "model_path"), ".model.robot"),
    **dict.fromkeys(("BatchMember", "BatchRun", "simulate_batch"), ".sim.batch"),
    **dict.fromkeys(("Tolerances", "simulate"), ".sim.continuous"),
    **dict.fromkeys(("Run", "load_run"), ".sim.run"),
    **dict.fromkeys(("SampledController", "simulate_sampled"), ".sim.sampled"),
}
#: Modules reached as attributes (``bt.metrics``, ``bt.viewer``, ``bt.sim``, ...).
_MODULES: dict[str, str] = {
    "metrics": ".analysis.metrics",
    **{name: f".{name}" for name in ("analysis", "cli", "control", "errors", "experiment",
                                      "model", "paper", "plots", "registry", "sim", "sweep",
                                      "viewer")},
}

__all__ = [
    "__version__", "BatchMember", "BatchRun", "BoundtrackError", "Certificate", "certify",
    "check_limits", "CheckFailed", "ConfigError", "CONTROLLERS", "default_experiment",
    "design_gains", "Experiment", "GainError", "Gains", "get_saturation", "InputError",
    "LinearFilter", "load_experiment", "load_robot", "load_run", "load_urdf", "make_controller",
    "metrics", "MinimumJerk", "model_path", "ModelError", "paper_trajectory", "RampedSinusoid",
    "register_saturation", "Robot", "Run", "SampledController", "Saturation", "SATURATIONS",
    "simulate", "simulate_batch", "simulate_sampled", "SimulationError", "Sinusoid",
    "spline_from_csv", "SplineTrajectory", "Tolerances", "TrackingController", "Trajectory",
    "TrajectoryError", "UnknownNameError",
]


def __getattr__(name: str) -> object:
    """Import the module defining ``name`` on first use, and keep the name in this module."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    elif name in _MODULES:
        value = importlib.import_module(_MODULES[name], __name__)
    else:
        raise AttributeError(f"module 'boundtrack' has no attribute {name!r}")
    globals()[name] = value  # later uses are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__, *_MODULES})


if TYPE_CHECKING:  # what type checkers and IDEs read; nothing of it runs
    from . import viewer as viewer
    from .analysis import metrics
    from .analysis.certificate import Certificate, certify, design_gains
    from .control.filter import LinearFilter
    from .control.law import CONTROLLERS, Gains, TrackingController, make_controller
    from .control.saturation import (
        SATURATIONS,
        Saturation,
        get_saturation,
        register_saturation,
    )
    from .control.trajectories import (
        MinimumJerk,
        RampedSinusoid,
        Sinusoid,
        SplineTrajectory,
        Trajectory,
        check_limits,
        paper_trajectory,
        spline_from_csv,
    )
    from .errors import (
        BoundtrackError,
        CheckFailed,
        ConfigError,
        GainError,
        InputError,
        ModelError,
        SimulationError,
        TrajectoryError,
        UnknownNameError,
    )
    from .experiment.config import Experiment, default_experiment, load_experiment
    from .model.catalog import load_robot
    from .model.load import load_urdf
    from .model.robot import Robot, model_path
    from .sim.batch import BatchMember, BatchRun, simulate_batch
    from .sim.continuous import Tolerances, simulate
    from .sim.run import Run, load_run
    from .sim.sampled import SampledController, simulate_sampled
