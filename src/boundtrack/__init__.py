"""boundtrack: bounded-input trajectory tracking for robot arms (Liu & Zhu 2009, Eq. (14))."""

__version__ = "0.1.0"

from . import metrics  # noqa: E402
from .batch import BatchMember, BatchRun, simulate_batch  # noqa: E402
from .certify import Certificate, certify, design_gains  # noqa: E402
from .config import Experiment, default_experiment, load_experiment  # noqa: E402
from .controllers import CONTROLLERS, Gains, TrackingController, make_controller  # noqa: E402
from .errors import (  # noqa: E402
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
from .filters import LinearFilter  # noqa: E402
from .robot import Robot, load_robot, load_urdf, model_path  # noqa: E402
from .run import Run, load_run  # noqa: E402
from .sampled import SampledController, simulate_sampled  # noqa: E402
from .saturation import SATURATIONS, Saturation, get_saturation, register_saturation  # noqa: E402
from .simulate import Tolerances, simulate  # noqa: E402
from .trajectories import (  # noqa: E402
    MinimumJerk,
    RampedSinusoid,
    Sinusoid,
    SplineTrajectory,
    Trajectory,
    check_limits,
    paper_trajectory,
    spline_from_csv,
)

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
        import importlib

        return importlib.import_module(".viewer", __name__)
    raise AttributeError(f"module 'boundtrack' has no attribute {name!r}")
