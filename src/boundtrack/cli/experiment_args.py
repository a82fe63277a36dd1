"""What ``track`` and ``certify`` share: an experiment named by a file or by ``--robot NAME``."""

from __future__ import annotations

import argparse
import os
from dataclasses import replace
from pathlib import Path

from .._checks import check_number
from ..control.trajectories import check_limits
from ..errors import InputError
from ..experiment.config import (
    default_experiment,
    experiment_from_dict,
    load_experiment,
    read_toml,
    robot_arguments,
)
from ..model.catalog import default_locks


def load(args: argparse.Namespace, for_runs: bool = True):  # noqa: ANN201
    """The experiment named by ``args.config`` / ``args.robot``, with command-line overrides;
    its trajectory is checked against the robot's limits over the duration that will run.
    ``for_runs=False`` (certify): a default experiment is not refused for the RK4 substeps a
    run of it would need."""
    if args.config is None and args.robot is None:
        raise InputError("an experiment is needed: give an experiment file (EXPERIMENT.toml) or "
                         "--robot NAME (boundtrack robots lists the names)")
    if args.config is not None and args.robot is not None:
        raise InputError(f"give an experiment file ({args.config}) or --robot {args.robot}, not "
                         "both: the file names its own robot")
    duration = getattr(args, "duration", None)
    if duration is not None:
        check_number(duration, "--duration", "s", lower=0.0, strict=True)
    effort = getattr(args, "effort_limit", None)
    lock = getattr(args, "lock", None)
    if lock is not None and not isinstance(lock, dict):
        raise InputError(f"--lock needs joint=value pairs [rad or m], e.g. "
                         f"wrist_3_joint=0,elbow_joint=1.2; got {lock!r}")
    dry = bool(getattr(args, "compensate_coulomb", False))
    if args.config is not None:
        # checked at the file's duration unless --duration replaces it
        if effort is None and lock is None and not dry:
            ex = load_experiment(args.config, check=duration is None)
        else:  # as if the file said effort_limit = ..., locked_joints = ... in [robot],
            # compensate_coulomb = true
            p = Path(args.config)
            data = read_toml(p, "experiment")
            if dry:
                data["compensate_coulomb"] = True
            if isinstance(data.get("robot"), dict):
                table = dict(data["robot"])
                if effort is not None:
                    table["effort_limit"] = effort
                if lock is not None:
                    target, _ = robot_arguments(table, str(p), p.parent)
                    held = table.get("locked_joints")
                    table["locked_joints"] = (dict(held) if isinstance(held, dict)
                                              else default_locks(target)) | lock
                data["robot"] = table
            ex = experiment_from_dict(data, where=str(p), base=p.parent, name=p.stem,
                                      check=duration is None)
        if duration is not None:
            ex = replace(ex, duration=float(duration))
            check_limits(ex.robot, ex.trajectory, ex.duration)
    box = bool(getattr(args, "within_limits", False))
    if args.config is None:  # checks the limits
        ex = default_experiment(args.robot, duration=float(duration or 10.0), effort_limit=effort,
                                within_limits=True if box else None, lock=lock,
                                compensate_coulomb=dry, for_runs=for_runs)
    elif box:
        ex = replace(ex, within_limits=True)
    _check_outputs_are_not_inputs(args, ex)
    if getattr(args, "mode", None):
        ex = replace(ex, mode=args.mode)
    rate = getattr(args, "rate", None)
    if rate is not None:
        check_number(rate, "--rate", "Hz", lower=0.0, strict=True)
        ex = replace(ex, rate=float(rate))
    return ex


#: The options of track, certify and compare that name a file they write.
OUTPUT_OPTIONS = (("--out", "out"), ("--write-config", "write_config"), ("--json", "json"))


def _check_outputs_are_not_inputs(args: argparse.Namespace, ex) -> None:  # noqa: ANN001
    """An output option naming a file the experiment is read from (the experiment file itself,
    its URDF or its CSV, through a link or a hard link too) is refused before any work: the
    file would be replaced, its comments lost."""
    inputs = [("the experiment file", args.config), ("the robot's URDF", ex.robot.source),
              ("the trajectory's CSV", ex.trajectory_spec.get("csv"))]
    for option, attr in OUTPUT_OPTIONS:
        out = getattr(args, attr, None)
        if out is None or not os.path.exists(out):
            continue
        for what, given in inputs:
            if given and os.path.exists(given) and os.path.samefile(out, given):
                raise InputError(
                    f"{option} {out}: is {what} this command reads ({given}); give another "
                    "name, so that the file stays as it is")
