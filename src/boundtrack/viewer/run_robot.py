"""The robot of a run: found from what the run records, with its visual geometry."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pinocchio as pin

from ..errors import BoundtrackError, ModelError
from ..model.catalog import load_robot
from ..model.load import load_urdf
from ..model.robot import Robot
from ..sim.run import Run


def robot_for_run(
    run: Run,
    robot: Robot | str | os.PathLike[str] | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] | None = None,
) -> Robot:
    """The run's robot with its visual geometry.

    ``robot`` overrides the run's (a :class:`Robot`, a known name or a URDF path). Otherwise the
    run's ``metadata["robot_source"]`` URDF is tried first (the file the run was made with), then
    its ``metadata["robot"]`` name (known arms bring their mesh folders and locked joints); the
    run's ``locked_joints`` and ``package_dirs`` are used when it records them. The first robot
    whose joints match the run's wins. ``package_dirs`` adds folders searched for ``package://``
    meshes.
    """
    meta: dict[str, Any] = dict(run.metadata)
    kwargs: dict[str, Any] = {"load_visuals": True}
    if meta.get("locked_joints"):
        kwargs["locked_joints"] = {str(k): float(v) for k, v in meta["locked_joints"].items()}
    dirs = [str(d) for d in (meta.get("package_dirs") or [])] + [
        str(d) for d in (package_dirs or [])
    ]
    if dirs:
        kwargs["package_dirs"] = dirs

    candidates: list[tuple[str, Callable[[], Robot]]] = []
    problems: list[str] = []
    if isinstance(robot, Robot):
        given = robot
        if given.visual_model is not None:
            candidates.append((given.name, lambda: given))
        else:
            kw = dict(kwargs, locked_joints=given.locked_joints or None)
            kw["package_dirs"] = list(given.package_dirs) + dirs or None
            candidates.append(
                (given.source, lambda: load_urdf(Path(given.source), name=given.name, **kw))
            )
    elif robot is not None:
        spec = robot
        candidates.append((str(spec), lambda: load_robot(spec, **kwargs)))
    else:
        source, name = str(meta.get("robot_source") or ""), str(meta.get("robot") or "")
        if source and Path(source).is_file():
            candidates.append((source, lambda: load_urdf(Path(source), name=name or None,
                                                         **kwargs)))
        elif source:
            problems.append(f"the run's URDF {source} does not exist here")
        if name:
            candidates.append((name, lambda: load_robot(name, **kwargs)))
    if not candidates:
        raise ModelError(
            "the run names no robot (metadata has no 'robot' or 'robot_source'); pass the robot: "
            "robot=... (CLI: --robot NAME_OR_URDF)"
        )
    for label, load in candidates:
        try:
            found = load()
            _check_joints(run, found)
        except BoundtrackError as exc:
            problems.append(f"{label}: {exc}")
            continue
        return found
    raise ModelError(
        "the run's robot could not be loaded with its visual geometry: "
        + "; ".join(problems)
        + ". Pass the robot (CLI: --robot NAME_OR_URDF) and the folders of its package:// meshes "
        "(CLI: --package-dir DIR)"
    )


def _check_joints(run: Run, robot: Robot) -> None:
    if run.dof != robot.nv:
        raise ModelError(
            f"the run has {run.dof} joints but robot {robot.name!r} has {robot.nv} "
            f"({', '.join(robot.joint_names)})"
        )
    names = run.metadata.get("joint_names")
    if isinstance(names, list) and names and names != list(robot.joint_names):
        raise ModelError(
            f"the run's joints {', '.join(map(str, names))} are not robot {robot.name!r}'s "
            f"({', '.join(robot.joint_names)})"
        )


def end_effector_frame(robot: Robot) -> str:
    """The default end-effector frame: the last body frame on the last joint of the chain."""
    model = robot.model
    last = model.njoints - 1
    bodies = [
        f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == last
    ]
    if bodies:
        return bodies[-1]
    return model.names[last]
