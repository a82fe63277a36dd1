"""What ``track`` and ``certify`` share: an experiment named by a file or by ``--robot NAME``."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_experiment_arguments(p: argparse.ArgumentParser, robot_help: str) -> None:
    """The positional experiment file and ``--robot NAME`` (give one of the two)."""
    p.add_argument("config", nargs="?", type=Path, help="experiment file (.toml)")
    p.add_argument("--robot", help=robot_help)


def load(args: argparse.Namespace):  # noqa: ANN201
    """The experiment named by ``args.config`` / ``args.robot``, with command-line overrides;
    its trajectory is checked against the robot's limits over the duration that will run."""
    from dataclasses import replace

    from ..control.trajectories import check_limits
    from ..errors import InputError
    from ..experiment.config import default_experiment, load_experiment

    if (args.config is None) == (args.robot is None):
        raise InputError("give an experiment file (CONFIG.toml) or --robot NAME, not both")
    duration = getattr(args, "duration", None)
    if duration is not None and not (duration > 0):
        raise InputError(f"--duration must be a positive number of seconds, got {duration}")
    if args.config is not None:
        # checked at the file's duration unless --duration replaces it
        ex = load_experiment(args.config, check=duration is None)
        if duration is not None:
            ex = replace(ex, duration=float(duration))
            check_limits(ex.robot, ex.trajectory, ex.duration)
    else:
        ex = default_experiment(args.robot, duration=float(duration or 10.0))  # checks the limits
    if getattr(args, "mode", None):
        ex = replace(ex, mode=args.mode)
    rate = getattr(args, "rate", None)
    if rate is not None:
        if not (rate > 0):
            raise InputError(f"--rate must be a positive number [Hz], got {rate}")
        ex = replace(ex, rate=float(rate))
    return ex
