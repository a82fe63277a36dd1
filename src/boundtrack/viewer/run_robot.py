"""The robot of a run: found from what the run records, with its visual geometry."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pinocchio as pin

from .._io import file_sha256
from ..errors import BoundtrackError, ModelError
from ..model.catalog import is_robot_name, load_robot, urdf_file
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
    run's ``metadata["robot_source"]`` URDF is loaded (the file the run was made with), or the
    arm its ``metadata["robot"]`` names when it records no file; the run's ``locked_joints`` and
    ``package_dirs`` are used when it records them. The robot's joints must match the run's.

    A recorded URDF is never silently replaced by a catalog arm of the same name (a user's
    ``arm.urdf`` may call itself ``ur5``): when it is not on this machine, is a relative path
    (relative to a folder the run may not have been made in), has changed since the run
    (``metadata["robot_sha256"]``) or does not load, a :class:`ModelError` says so and names
    ``--robot``. The name is tried after the file only when it reads that very file (a catalog
    arm's default locked joints). ``package_dirs`` adds folders searched for ``package://``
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
        candidates = _recorded_robot(meta, kwargs)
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
            problems.append(str(exc) if str(exc).startswith(label) else f"{label}: {exc}")
            continue
        return found
    if robot is not None:  # given: "pass the robot" is no fix
        raise ModelError(
            "the robot given for this run (--robot) could not be used: " + "; ".join(problems)
            + ". Give the arm the run was made with, and the folders of its package:// meshes "
            "when they are elsewhere (--package-dir DIR)"
        )
    raise ModelError(
        "the run's robot could not be loaded with its visual geometry: "
        + "; ".join(problems)
        + ". Pass the robot (CLI: --robot NAME_OR_URDF) and the folders of its package:// meshes "
        "(CLI: --package-dir DIR)"
    )


def _recorded_robot(
    meta: dict[str, Any], kwargs: dict[str, Any]
) -> list[tuple[str, Callable[[], Robot]]]:
    """How to load the robot a run records (see :func:`robot_for_run`); raises when its URDF
    cannot be trusted to be the run's."""
    source, name = str(meta.get("robot_source") or ""), str(meta.get("robot") or "")
    if not source:
        return [(name, lambda: load_robot(name, **kwargs))] if name else []
    fix = "pass the robot the run was made with: --robot NAME_OR_URDF"
    if name and is_robot_name(name):
        fix += f" (--robot {name} if the run was made with the arm {name!r})"
    path, recorded = Path(source), meta.get("robot_sha256")
    if not path.is_absolute() and not recorded:
        raise ModelError(
            f"the run records its URDF as the relative path {source!r}, relative to the folder "
            f"the run was made in, which need not be this one ({Path.cwd()}); it is not guessed: "
            f"{fix}"
        )
    if not path.is_file():
        raise ModelError(
            f"the run's URDF {source} does not exist here, and a catalog arm of the same name "
            f"need not be the same arm: {fix}"
        )
    now = file_sha256(path)
    if isinstance(recorded, str) and now != recorded:
        raise ModelError(
            f"the run's URDF {source} changed since the run was made (sha256 {recorded[:8]}.. "
            f"-> {(now or 'unreadable')[:8]}..): {fix}"
        )
    found = [(source, lambda: load_urdf(path, name=name or None, **kwargs))]
    if name and is_robot_name(name) and _same_file(urdf_file(name), path):
        found.append((name, lambda: load_robot(name, **kwargs)))  # its default locks
    return found


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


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
