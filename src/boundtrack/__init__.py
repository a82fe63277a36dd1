"""boundtrack: bounded-input trajectory tracking for robot arms (Liu & Zhu 2009, Eq. (14))."""

import importlib

from ._version import __version__
from .analysis import metrics  # noqa: E402
from .analysis.certificate import Certificate, certify, design_gains  # noqa: E402
from .control.filter import LinearFilter  # noqa: E402
from .control.law import CONTROLLERS, Gains, TrackingController, make_controller  # noqa: E402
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
from .experiment.config import Experiment, default_experiment, load_experiment  # noqa: E402
from .model.catalog import load_robot
from .model.load import load_urdf
from .model.robot import Robot, model_path  # noqa: E402
from .sim.batch import BatchMember, BatchRun, simulate_batch  # noqa: E402
from .sim.continuous import Tolerances, simulate  # noqa: E402
from .sim.run import Run, load_run  # noqa: E402
from .sim.sampled import SampledController, simulate_sampled  # noqa: E402

__all__ = [
    "Certificate",
    "Experiment",
    "MinimumJerk",
    "SampledController",
    "Sinusoid",
    "SplineTrajectory",
    "certify",
    "check_limits",
    "default_experiment",
    "design_gains",
    "load_experiment",
    "simulate_sampled",
    "spline_from_csv",
    "CONTROLLERS",
    "SATURATIONS",
    "BatchMember",
    "BatchRun",
    "BoundtrackError",
    "CheckFailed",
    "ConfigError",
    "GainError",
    "Gains",
    "InputError",
    "LinearFilter",
    "ModelError",
    "RampedSinusoid",
    "Robot",
    "Run",
    "Saturation",
    "SimulationError",
    "Tolerances",
    "TrackingController",
    "Trajectory",
    "TrajectoryError",
    "UnknownNameError",
    "__version__",
    "get_saturation",
    "load_robot",
    "load_run",
    "load_urdf",
    "make_controller",
    "metrics",
    "model_path",
    "paper_trajectory",
    "register_saturation",
    "simulate",
    "simulate_batch",
]


def __getattr__(name: str) -> object:
    """``boundtrack.viewer`` loads on first use (it imports meshcat and tornado)."""
    if name == "viewer":
        return importlib.import_module(".viewer", __name__)
    raise AttributeError(f"module 'boundtrack' has no attribute {name!r}")
