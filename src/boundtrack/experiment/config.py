"""Experiment files in TOML: robot, trajectory, controller, gains, initial state, simulation.

An experiment file (read with :mod:`tomllib`; every key is optional except those marked)::

    duration = 10.0            # [s]
    controller = "liu_zhu"     # a name of boundtrack.CONTROLLERS
    clip = false               # saturate the applied torque at tau_M
    compensate_coulomb = false # add the URDF's dry friction F_c tanh(q̇d / v_s) to the
                               # feedforward (an extension of Eq. (14)'s F_v q̇d)
    mode = "sampled"           # "sampled" (fixed-rate control, ZOH) or "continuous" (LSODA)
    output_rate = 1000.0       # [Hz] output grid of continuous-time runs

    [robot]                    # (needed) name = "ur5" (boundtrack robots) or path = "arm.urdf"
    name = "panda"
    locked_joints = { panda_finger_joint1 = 0.0, panda_finger_joint2 = 0.0 }   # [rad or m]
    # effort_limit, friction: override tau_M [N.m], F_v [N.m.s/rad]; package_dirs = [...]

    [trajectory]               # type = paper | ramped_sinusoid | sinusoid | minimum_jerk | spline
    type = "ramped_sinusoid"   # parameters in rad, rad/s, 1/s^3, s (see
    boundtrack.control.trajectories)
    offset = [0.0, -0.78, 0.0, -2.36, 0.0, 1.57, 0.78]
    amplitude = 0.2
    omega = 1.0
    # type = "spline": csv = "waypoints.csv" (relative to this file), unit = "rad" | "deg"
    # (degrees for the revolute joints; a prismatic joint's positions stay in m)

    [gains]                    # a number (all joints), a list (one per joint) or { joint = value }
    kp = 20.0                  # K_p [N.m]
    kd = 5.0                   # K_d [N.m]
    ke = 1.0                   # K_e >= 1 [1/rad]
    kxi = 1.0                  # K_xi >= 1 [s/rad]
    u = 200.0                  # U [1/s]

    [initial]
    q0 = "start"               # "start" (q_d(0)) or a list [rad]
    offset = -0.1              # added to q0 [rad]
    v0 = 0.0                   # [rad/s]
    filter = "zero"            # r(0): "zero", "steady" or a list [rad/s]

    [sampled]                  # used when mode = "sampled"
    rate = 1000.0              # control rate [Hz]
    substeps = 1               # RK4 steps per control period

    [certify]
    margin = 0.05              # certified when bound <= (1 - margin) tau_M
    within_limits = false      # true: certify only q inside the position limits (gravity bounded
                               # over that box; see boundtrack.analysis.certificate)

Unknown keys are rejected with the list of valid ones; relative paths are read from the file's
folder, and a leading ``~`` is the user's home folder, as in a shell. :func:`default_experiment`
builds a sensible experiment for any arm from its limits (used by ``boundtrack track --robot
NAME``). A file without [trajectory] takes the default experiment's
trajectory, gains, [initial], [sampled] and [certify] where it gives none (so a file with only
[robot] is ``track --robot NAME`` for that arm); a file without [gains] takes the default gains
for its trajectory.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .._checks import MAX_SUBSTEPS, check_keys, check_number, check_substeps, joint_vector
from .._io import existing_file, folder_problem, user_path
from ..analysis.certificate import (
    explain_no_room,
    feedforward_bound,
    feedforward_terms,
    model_bounds,
)
from ..control.filter import INITIAL_STATES
from ..control.law import CONTROLLERS, Gains, TrackingController, make_controller
from ..control.trajectories import (
    TRAJECTORIES,
    RampedSinusoid,
    Trajectory,
    check_limits,
    make_trajectory,
    spline_from_csv,
)
from ..errors import (
    CheckFailed,
    ConfigError,
    GainError,
    InputError,
    ModelError,
    UnknownNameError,
    closest,
)
from ..model.catalog import default_locks, is_robot_name, resolve
from ..model.dynamics import mass_matrix
from ..model.robot import Robot
from ..sim.modes import SIMULATORS, Setting
from ..sim.run import Run

#: Valid keys per table ("" is the top level).
SCHEMA: dict[str, tuple[str, ...]] = {
    "": ("duration", "controller", "clip", "compensate_coulomb", "mode", "output_rate", "robot",
         "trajectory", "gains", "initial", "sampled", "certify"),
    "robot": ("name", "path", "locked_joints", "effort_limit", "friction", "package_dirs"),
    "gains": ("kp", "kd", "ke", "kxi", "u"),
    "initial": ("q0", "offset", "v0", "filter"),
    "sampled": ("rate", "substeps"),
    "certify": ("margin", "within_limits"),
}
MODES = tuple(SIMULATORS)


def _guess(name: object, known: Iterable[str]) -> str:
    """``"; did you mean 'liu_zhu'? "`` for a name close to one of ``known``, else ``"; "``
    (what comes before the list of valid names)."""
    match = closest(name, known) if isinstance(name, str) else None
    return f"; did you mean {match!r}? " if match else "; "


def _trajectory_keys(kind: str) -> tuple[str, ...]:
    _, required, optional = TRAJECTORIES[kind]
    extra = ("csv", "unit") if kind == "spline" else ()
    return ("type",) + required + optional + extra


def _per_joint(value: Any, robot: Robot, what: str, unit: str) -> np.ndarray:
    """One value per joint of ``robot`` [``unit``] (:func:`~boundtrack._checks.joint_vector`)."""
    return joint_vector(value, robot.joint_names, what, unit, error=ConfigError)


def _positive(value: Any, what: str, unit: str) -> float:
    """A positive finite number [``unit``] (:func:`~boundtrack._checks.check_number`)."""
    return check_number(value, what, unit, lower=0.0, strict=True, error=ConfigError)


@dataclass
class Experiment:
    """One tracking experiment: everything ``boundtrack track`` and ``certify`` need."""

    robot: Robot
    trajectory: Trajectory
    gains: Gains
    controller_name: str = "liu_zhu"
    #: Add the believed dry friction F_c tanh(q̇d / v_s) to the feedforward
    #: (:class:`~boundtrack.control.law.TrackingController`'s ``compensate_coulomb``).
    compensate_coulomb: bool = False
    duration: float = 10.0
    q0: np.ndarray | None = None
    v0: np.ndarray | None = None
    filter_init: str | np.ndarray = "zero"
    clip: bool = False
    mode: str = "sampled"
    rate: float = 1000.0
    substeps: int = 1
    output_rate: float = 1000.0
    margin: float = 0.0
    #: Certify within the joint limits (gravity bounded over the position-limit box only).
    within_limits: bool = False
    #: Why the default experiment certifies within the limits ("" otherwise), e.g. "over all
    #: configurations the feedforward bound leaves no torque for feedback ...".
    region_note: str = ""
    name: str = "experiment"
    robot_spec: dict[str, Any] = field(default_factory=dict)
    trajectory_spec: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def controller(self) -> TrackingController:
        """The named instance of Eq. (14) with this experiment's gains."""
        return make_controller(self.controller_name, self.robot, self.gains,
                               compensate_coulomb=self.compensate_coulomb)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q(0) [rad], q̇(0) [rad/s]); q(0) defaults to q_d(0)."""
        q0 = self.trajectory.evaluate(0.0)[0] if self.q0 is None else np.asarray(self.q0, float)
        v0 = np.zeros(self.robot.nv) if self.v0 is None else np.asarray(self.v0, float)
        return q0, v0

    def run(self, progress: Any = None) -> Run:
        """Simulate the experiment with the simulator of its ``mode`` and return the run."""
        q0, v0 = self.initial_state()
        setting = Setting(q0=q0, v0=v0, filter_init=self.filter_init, clip=self.clip,
                          rate=self.rate, substeps=self.substeps, output_rate=self.output_rate,
                          metadata={"experiment": self.name, "experiment_source": self.source})
        return SIMULATORS.get(self.mode).run(self.controller(), self.trajectory, self.duration,
                                             setting, progress)

    def with_gains(self, gains: Gains) -> Experiment:
        """A copy with other gains."""
        return replace(self, gains=gains)

    def to_dict(self) -> dict[str, Any]:
        """The experiment as TOML-ready tables (lists of floats, SI units)."""
        init: dict[str, Any] = {"q0": "start" if self.q0 is None else _floats(self.q0)}
        if self.v0 is not None:
            init["v0"] = _floats(self.v0)
        init["filter"] = (self.filter_init if isinstance(self.filter_init, str)
                          else _floats(self.filter_init))
        out: dict[str, Any] = {
            "duration": self.duration,
            "controller": self.controller_name,
            "clip": self.clip,
            "mode": self.mode,
        }
        if self.compensate_coulomb:
            out["compensate_coulomb"] = True
        if self.mode == "continuous":
            out["output_rate"] = self.output_rate
        out["robot"] = dict(self.robot_spec) or {"path": self.robot.source}
        out["trajectory"] = dict(self.trajectory_spec) or _trajectory_spec(self.trajectory)
        out["gains"] = {k: _floats(v) for k, v in self.gains.to_dict().items()}
        out["initial"] = init
        out["sampled"] = {"rate": self.rate, "substeps": self.substeps}
        out["certify"] = {"margin": self.margin, "within_limits": self.within_limits}
        return out

    def to_toml(self, header: str = "", relative_to: str | os.PathLike[str] | None = None) -> str:
        """The experiment as a TOML file that :func:`load_experiment` reads back: the same arm,
        trajectory and numbers (floats written exactly). With ``relative_to`` (the folder the
        file is written to), the URDF, CSV and package folders are written relative to it."""
        lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
        data = self.to_dict()
        if relative_to is not None:
            data = _relative_files(data, Path(relative_to))
        return ("\n".join(lines) + "\n\n" if lines else "") + dumps(data)


def _relative_files(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``data`` with its file paths ([robot] path and package_dirs, [trajectory] csv) relative
    to ``folder`` (absolute where no relative path leads there, as across Windows drives)."""

    def rel(path: str) -> str:
        try:
            return os.path.relpath(Path(path).resolve(), folder.resolve())
        except ValueError:
            return path

    robot, traj = dict(data["robot"]), dict(data["trajectory"])
    if "path" in robot:
        robot["path"] = rel(robot["path"])
    if "package_dirs" in robot:
        robot["package_dirs"] = [rel(d) for d in robot["package_dirs"]]
    if "csv" in traj:
        traj["csv"] = rel(traj["csv"])
    return dict(data, robot=robot, trajectory=traj)


def _floats(value: Any) -> list[float]:
    return [float(x) for x in np.asarray(value, dtype=float).reshape(-1)]


def _trajectory_spec(tr: Trajectory) -> dict[str, Any]:
    d = dict(tr.describe())
    d.pop("units", None)
    d.pop("source", None)
    d.pop("joint_names", None)
    return {k: (v if not isinstance(v, np.ndarray) else v.tolist()) for k, v in d.items()}


# --------------------------------------------------------------------------------------------
# TOML writing (tomllib only reads; tomli-w writes)
# --------------------------------------------------------------------------------------------


def _toml_ready(value: Any, where: str) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists, refusing what TOML
    cannot hold (a non-finite number, None, another object) with a ConfigError naming the key."""
    if isinstance(value, dict):
        return {str(k): _toml_ready(v, f"{where}.{k}" if where else str(k))
                for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_toml_ready(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        x = float(value)
        if not math.isfinite(x):
            raise ConfigError(f"{where}: cannot write the non-finite number {x} to TOML")
        return x
    if isinstance(value, str):
        return value
    raise ConfigError(f"{where}: cannot write {value!r} ({type(value).__name__}) to TOML")


def dumps(data: dict[str, Any]) -> str:
    """TOML text of ``data``, written by tomli-w: scalars first, then one [table] per mapping.
    :mod:`tomllib` reads it back equal (floats exactly, strings with any character)."""
    return tomli_w.dumps(_toml_ready(data, ""))

# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------


def robot_arguments(
    spec: dict[str, Any], where: str, base: Path, section: str = "robot"
) -> tuple[str, dict[str, Any]]:
    """The arm a ``[robot]`` table names (a catalog name, or a URDF path relative to ``base``)
    and the keyword arguments :func:`~boundtrack.model.catalog.resolve` loads it with.

    ``section`` names the table in messages (``"setup.robot"`` in sweep files)."""
    check_keys(spec, SCHEMA["robot"], where, section=section, error=ConfigError)
    if ("name" in spec) == ("path" in spec):
        raise ConfigError(
            f"{where}: [{section}] needs exactly one of name = \"ur5\" (see boundtrack robots) "
            "or path = \"arm.urdf\""
        )
    key = "name" if "name" in spec else "path"
    if not isinstance(spec[key], str) or not spec[key]:
        what = "a robot name" if key == "name" else "the path of a .urdf file"
        raise ConfigError(f"{where}: [{section}] {key} must be {what} in quotes, got "
                          f"{spec[key]!r}" + (" (empty)" if spec[key] == "" else ""))
    kwargs: dict[str, Any] = {k: spec[k] for k in ("locked_joints", "effort_limit", "friction")
                              if k in spec}
    if "locked_joints" in kwargs and not isinstance(kwargs["locked_joints"], dict):
        raise ConfigError(
            f"{where}: [{section}] locked_joints must be a table {{ joint = value }} [rad or m]"
        )
    if "package_dirs" in spec:
        dirs = spec["package_dirs"]
        if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
            raise ConfigError(f"{where}: [{section}] package_dirs must be a list of folder names")
        kwargs["package_dirs"] = [str(user_path(d, base).resolve()) for d in dirs]
        bad = []
        for d in dirs:
            full = user_path(d, base)
            why = folder_problem(full)
            if why is not None:
                bad.append(f"{d!r}" + (f" ({full})" if str(full) != d else "") + f": {why}")
        if bad:
            raise ConfigError(
                f"{where}: [{section}] package_dirs: {'; '.join(bad)}; give folders that exist "
                "(relative to the file's folder), each holding a package the meshes name "
                "(package://NAME/... is read from DIR/NAME/...)")
    return spec.get("name") or str(user_path(spec["path"], base)), kwargs


def load_robot_table(spec: dict[str, Any], where: str, base: Path) -> Robot:
    """The arm of a ``[robot]`` table (:func:`robot_arguments`), loaded."""
    target, kwargs = robot_arguments(spec, where, base)
    return resolve(target, **kwargs)


def trajectory_from_dict(spec: dict[str, Any], robot: Robot, where: str, base: Path) -> Trajectory:
    """The trajectory of a ``[trajectory]`` table for ``robot``; a ``csv`` is read from ``base``."""
    kind = spec.get("type")
    if kind is None:
        raise ConfigError(
            f"{where}: [trajectory] needs type = one of {', '.join(TRAJECTORIES)}"
        )
    if kind not in TRAJECTORIES:
        raise ConfigError(
            f"{where}: [trajectory] type {kind!r} is unknown{_guess(kind, TRAJECTORIES)}valid: "
            f"{', '.join(TRAJECTORIES)}"
        )
    check_keys(spec, _trajectory_keys(kind), where, section="trajectory", error=ConfigError)
    params = {k: v for k, v in spec.items() if k != "type"}
    if kind == "spline" and "csv" in params:
        if "times" in params or "points" in params:
            raise ConfigError(f"{where}: [trajectory] give either csv = ... or times and points")
        if not isinstance(params["csv"], str) or not params["csv"].strip():
            raise ConfigError(f"{where}: [trajectory] csv must be the name of a CSV file in "
                              f"quotes (csv = \"waypoints.csv\"), got {params['csv']!r}")
        return spline_from_csv(user_path(params["csv"], base), robot.joint_names,
                               unit=params.get("unit", "rad"), joint_units=robot.position_units)
    if kind == "spline":
        unit = params.pop("unit", "rad")  # inline points take the unit too, as a CSV does
        if unit not in ("rad", "deg"):
            raise ConfigError(f"{where}: [trajectory] unit {unit!r} is unknown; valid: rad, deg")
        if unit == "deg" and "points" in params:  # the revolute joints' columns: m stay m
            try:
                points = np.asarray(params["points"], dtype=float)
                per_joint = points.ndim == 2 and points.shape[1] == robot.nv
                scale = np.where(robot.revolute, np.pi / 180.0, 1.0) if per_joint else (
                    np.pi / 180.0)  # of another shape: make_trajectory says so
                params["points"] = (points * scale).tolist()
            except (TypeError, ValueError):
                pass  # not numbers: make_trajectory says so
    return make_trajectory(kind, **params)


def mode_from(value: Any, where: str) -> str:
    """A simulation ``mode``: a name of :data:`~boundtrack.sim.modes.SIMULATORS`."""
    try:
        SIMULATORS.get(value)
    except UnknownNameError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return value


def switch_from(value: Any, where: str, key: str) -> bool:
    """The switch ``key``: true or false."""
    if not isinstance(value, bool):
        raise ConfigError(f"{where}: {key} must be true or false, got {value!r}")
    return value


def clip_from(value: Any, where: str) -> bool:
    """``clip``: true or false (saturate the applied torque at tau_M)."""
    return switch_from(value, where, "clip")


def initial_filter(
    value: Any, where: str, robot: Robot | None = None, section: str = "initial"
) -> str | np.ndarray:
    """The filter's start r(0) of ``[initial] filter``: "zero", "steady" or, given the robot,
    one value per joint [rad/s]."""
    if isinstance(value, str):
        if value not in INITIAL_STATES:
            raise ConfigError(f"{where}: [{section}] filter {value!r} is unknown"
                              f"{_guess(value, INITIAL_STATES)}valid: "
                              f"{', '.join(INITIAL_STATES)}" + (" or a list r(0) [rad/s]"
                                                                if robot is not None else ""))
        return value
    if robot is None:
        raise ConfigError(f"{where}: [{section}] filter must be one of "
                          f"{', '.join(INITIAL_STATES)}, got {value!r}")
    return _per_joint(value, robot, f"{where}: [{section}] filter", "rad/s")


def gains_from_dict(table: dict[str, Any], robot: Robot, where: str) -> Gains:
    """The :class:`Gains` of a ``[gains]`` table (kp and kd required) for ``robot``."""
    check_keys(table, SCHEMA["gains"], where, section="gains", error=ConfigError)
    if "kp" not in table or "kd" not in table:
        raise ConfigError(f"{where}: [gains] needs kp and kd [N.m] (ke, kxi, u are optional)")
    try:
        return Gains.for_robot(robot, **table)
    except GainError as exc:  # the file and its table before the gain's own words
        exc.args = (f"{where}: [gains] {exc}",)
        raise


def initial_state(
    init: dict[str, Any], robot: Robot, trajectory: Trajectory, where: str
) -> tuple[np.ndarray | None, np.ndarray | None, str | np.ndarray]:
    """(q(0) [rad or m] or None for q_d(0), q̇(0) [rad/s or m/s] or None for rest, the filter's
    start) of an ``[initial]`` table; q(0) must lie inside the joint limits."""
    check_keys(init, SCHEMA["initial"], where, section="initial", error=ConfigError)
    q0_spec = init.get("q0", "start")
    if isinstance(q0_spec, str) and q0_spec != "start":
        raise ConfigError(f"{where}: [initial] q0 must be \"start\" or a list [rad or m]")
    if q0_spec == "start":
        q0 = trajectory.evaluate(0.0)[0]
    else:
        q0 = _per_joint(q0_spec, robot, f"{where}: [initial] q0", "rad or m")
    if "offset" in init:
        q0 = q0 + _per_joint(init["offset"], robot, f"{where}: [initial] offset", "rad or m")
    _check_start(q0, q0_spec == "start", robot, trajectory, where)
    units = robot.position_units
    v0 = (_per_joint(init["v0"], robot, f"{where}: [initial] v0", "rad/s or m/s")
          if "v0" in init else None)
    for i, j in enumerate(robot.joint_names if v0 is not None else ()):
        if abs(v0[i]) > robot.velocity_limit[i]:  # type: ignore[index]
            u = units[i]
            raise ConfigError(
                f"{where}: [initial] v0 of joint {j!r} is {v0[i]:.4g} {u}/s, beyond its "  # type: ignore[index]
                f"velocity limit {robot.velocity_limit[i]:.4g} {u}/s; give a speed the arm "
                "can have (or raise <limit velocity> in the URDF)"
            )
    filt = initial_filter(init.get("filter", "zero"), where, robot)
    given = not (isinstance(q0_spec, str) and "offset" not in init)
    return (q0 if given else None), v0, filt


def _check_start(q0: np.ndarray, from_start: bool, robot: Robot, trajectory: Trajectory,
                 where: str) -> None:
    """ConfigError naming the first joint whose q(0) [rad or m] is outside its limits: the
    trajectory's own start when it is outside (``from_start``: q(0) is q_d(0), plus any
    offset), else q(0) with its parts."""
    units = robot.position_units
    for i, j in enumerate(robot.joint_names):
        if robot.lower[i] <= q0[i] <= robot.upper[i]:
            continue
        u, lim = units[i], f"[{robot.lower[i]:.4g}, {robot.upper[i]:.4g}] {units[i]}"
        start = trajectory.evaluate(0.0)[0][i] if from_start else 0.0
        if from_start and not (robot.lower[i] <= start <= robot.upper[i]):
            deg = f" ({np.degrees(start):.4g} deg)" if u == "rad" else ""
            raise ConfigError(
                f"{where}: the trajectory starts outside the limits of joint {j!r}: q_d(0) = "
                f"{start:.4g} {u}{deg}, limits {lim} ([initial] q0 = \"start\" starts the arm "
                "there); bring the trajectory inside the limits")
        parts = (f" (q_d(0) = {start:.4g} {u} plus [initial] offset {q0[i] - start:.4g} {u})"
                 if from_start else "")
        raise ConfigError(
            f"{where}: [initial] q0 of joint {j!r} is {q0[i]:.4g} {u}{parts}, outside its "
            f"limits {lim}" + (" (angles here are radians, not degrees)"
                               if u == "rad" and abs(q0[i]) > 2 * np.pi else ""))


def _sampled_and_margin(data: dict[str, Any], where: str) -> tuple[float, int, float, bool]:
    """([sampled] rate [Hz], [sampled] substeps, [certify] margin, [certify] within_limits)."""
    samp = data.get("sampled", {})
    check_keys(samp, SCHEMA["sampled"], where, section="sampled", error=ConfigError)
    rate = _positive(samp.get("rate", 1000.0), f"{where}: [sampled] rate", "Hz")
    substeps = check_substeps(samp.get("substeps", 1), f"{where}: [sampled] substeps",
                              error=ConfigError)
    cert = data.get("certify", {})
    check_keys(cert, SCHEMA["certify"], where, section="certify", error=ConfigError)
    margin = check_number(cert.get("margin", 0.0), f"{where}: [certify] margin", error=ConfigError)
    if not (0.0 <= margin < 1.0):
        raise ConfigError(f"{where}: [certify] margin must be a fraction in [0, 1), got {margin}")
    within_limits = switch_from(cert.get("within_limits", False), where, "[certify] within_limits")
    return rate, substeps, margin, within_limits


def _check_tables(data: dict[str, Any], where: str) -> None:
    check_keys(data, SCHEMA[""], where, section="", error=ConfigError)
    for section in ("robot", "trajectory", "gains", "initial", "sampled", "certify"):
        if section in data and not isinstance(data[section], dict):
            raise ConfigError(f"{where}: {section} must be a table [{section}]")
    if "robot" not in data:
        raise ConfigError(f"{where}: a [robot] table is needed (name = \"ur5\" or path = ...)")


def _resolved_specs(data: dict[str, Any], base: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The [robot] and [trajectory] tables with their files as absolute paths."""
    robot_spec = dict(data["robot"])
    if "path" in robot_spec:
        robot_spec["path"] = str(user_path(robot_spec["path"], base).resolve())
    if isinstance(robot_spec.get("package_dirs"), list):
        robot_spec["package_dirs"] = [str(user_path(d, base).resolve())
                                      for d in robot_spec["package_dirs"]]
    traj_spec = dict(data["trajectory"])
    if "csv" in traj_spec:
        traj_spec["csv"] = str(user_path(traj_spec["csv"], base).resolve())
    return robot_spec, traj_spec


def experiment_from_dict(data: dict[str, Any], *, where: str = "experiment",
                         base: str | os.PathLike[str] = ".", name: str = "experiment",
                         check: bool = True) -> Experiment:
    """An :class:`Experiment` from parsed TOML tables (see the module docstring)."""
    base = Path(base)
    _check_tables(data, where)
    robot = load_robot_table(data["robot"], where, base)
    if "trajectory" not in data or "gains" not in data:
        data = _with_defaults(data, robot, where, base)
    trajectory = trajectory_from_dict(data["trajectory"], robot, where, base)
    if trajectory.dof != robot.nv:
        held = [j for j in robot.locked_joints if j not in robot.joint_names]
        raise ConfigError(
            f"{where}: the trajectory has {trajectory.dof} joints, robot {robot.name} has "
            f"{robot.nv} ({', '.join(robot.joint_names)})"
            + (f"; {', '.join(held)} locked (the file's [robot] locked_joints, or --lock): "
               "give the trajectory, gains and initial state one entry per joint left, or lock "
               "fewer joints" if held and trajectory.dof > robot.nv else "")
        )
    gains = gains_from_dict(data.get("gains", {}), robot, where)
    controller = data.get("controller", "liu_zhu")
    if controller not in CONTROLLERS:
        raise ConfigError(
            f"{where}: controller {controller!r} is unknown{_guess(controller, CONTROLLERS)}"
            f"valid: {', '.join(CONTROLLERS)}"
        )
    duration = _positive(data.get("duration", 10.0), f"{where}: duration", "s")
    mode = mode_from(data.get("mode", "sampled"), where)
    clip = clip_from(data.get("clip", False), where)
    dry = switch_from(data.get("compensate_coulomb", False), where, "compensate_coulomb")
    output_rate = _positive(data.get("output_rate", 1000.0), f"{where}: output_rate", "Hz")
    q0, v0, filt = initial_state(data.get("initial", {}), robot, trajectory, where)
    rate, substeps, margin, within_limits = _sampled_and_margin(data, where)
    if check:
        check_limits(robot, trajectory, duration)
    robot_spec, traj_spec = _resolved_specs(data, base)
    return Experiment(
        robot=robot, trajectory=trajectory, gains=gains, controller_name=controller,
        compensate_coulomb=dry, duration=duration, q0=q0, v0=v0, filter_init=filt, clip=clip,
        mode=mode, rate=rate,
        substeps=substeps, output_rate=output_rate, margin=margin, within_limits=within_limits,
        name=name, robot_spec=robot_spec, trajectory_spec=traj_spec, source=where,
    )


def _with_defaults(data: dict[str, Any], robot: Robot, where: str, base: Path) -> dict[str, Any]:
    """``data`` with what it leaves out taken from the arm's defaults: without [gains], the
    gains :func:`default_gains` gives its trajectory; without [trajectory], the tables of
    :func:`default_experiment` it does not give (trajectory, gains, initial, sampled, certify)."""
    duration = _positive(data.get("duration", 10.0), f"{where}: duration", "s")
    dry = switch_from(data.get("compensate_coulomb", False), where, "compensate_coulomb")
    out = dict(data)
    if "trajectory" in data:
        trajectory = trajectory_from_dict(data["trajectory"], robot, where, base)
        if trajectory.dof == robot.nv:  # else the caller names the mismatch
            gains = default_gains(robot, trajectory, duration, coulomb=dry)
            out["gains"] = {k: _floats(v) for k, v in gains.to_dict().items()}
        return out
    defaults = default_experiment(robot, duration, compensate_coulomb=dry).to_dict()
    for key in ("trajectory", "gains", "initial", "sampled", "certify"):
        out.setdefault(key, defaults[key])
    return out


def read_toml(path: str | os.PathLike[str], kind: str) -> dict[str, Any]:
    """The parsed TOML document of a ``kind`` file (experiment, sweep); a missing file, bad TOML
    or a file that is not UTF-8 text raises ConfigError naming the file."""
    article = "an" if kind[:1] in "aeiou" else "a"
    p = existing_file(path, ConfigError, missing=f"no such {kind} file",
                      kind=f"{article} {kind} file",
                      give=f"give the path of {article} {kind} file (.toml)")
    try:  # utf-8-sig: a byte-order mark (Windows editors write one) is not part of the text
        return tomllib.loads(p.read_text(encoding="utf-8-sig"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}{_not_toml_hint(p, kind)}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not a UTF-8 text file ({exc}; {_line_of(exc)})"
                          f"{_not_toml_hint(p, kind)}") from exc
    except RecursionError:
        raise ConfigError(f"{p}: arrays or tables nested too deeply to read; a file of this kind "
                          "needs at most a few levels") from None
    except OSError as exc:  # unreadable: permissions, a folder, an I/O error
        raise ConfigError(f"{p}: cannot be read ({exc.strerror or exc})") from None


def _line_of(exc: UnicodeDecodeError) -> str:
    """Where the byte that is not UTF-8 is, as a TOML error says it: "at line 3, column 9"."""
    before = exc.object[: exc.start]
    line, column = before.count(b"\n") + 1, exc.start - before.rfind(b"\n")
    return f"at line {line}, column {column}"


def _not_toml_hint(p: Path, kind: str) -> str:
    """What a file that is not TOML probably is, by its suffix, and where it goes instead."""
    suffix = p.suffix.lower()
    if suffix == ".urdf":
        where = ("--robot " + str(p) if kind == "experiment"
                 else f'[setup.robot] path = "{p.name}"')
        return f"; {p.name} is a URDF: give it as {where}"
    if suffix == ".npz":
        return f"; {p.name} is a saved run: draw it with boundtrack plot or boundtrack view"
    if suffix == ".csv":
        return (f"; {p.name} is a CSV table: waypoints go in an experiment's [trajectory] as "
                f'type = "spline", csv = "{p.name}"')
    return ""


def load_experiment(path: str | os.PathLike[str], *, check: bool = True) -> Experiment:
    """Read an experiment TOML file (module docstring); errors name the key and the fix."""
    p = Path(path)
    data = read_toml(p, "experiment")
    if "sweep" in data or "setup" in data:
        raise ConfigError(f"{p} is a sweep file (it has [sweep] / [setup]), not an experiment: "
                          f"run it with boundtrack sweep {p}")
    return experiment_from_dict(data, where=str(p), base=p.parent, name=p.stem, check=check)


# --------------------------------------------------------------------------------------------
# a default experiment from an arm's limits
# --------------------------------------------------------------------------------------------

#: Closed-loop design targets of :func:`default_experiment`.
DEFAULT_DAMPING = 0.8  # damping ratio of each joint's error dynamics
DEFAULT_MAX_OMEGA = 30.0  # [rad/s] natural frequency cap (0.03 rad per period at 1 kHz)
DEFAULT_FEEDBACK_SHARE = 0.8  # share of the torque room left by the feedforward given to feedback
DEFAULT_MARGIN = 0.1  # the default setting is certified with this margin
DEFAULT_STEP_ANGLE = 0.2  # [rad] the feedback's fastest mode advances at most this per period
DEFAULT_RATE = 1000.0  # [Hz] control rate of the default experiment
DEFAULT_POLE_STEP = 0.5  # a joint's friction pole f_v / m times the RK4 step, at most
DEFAULT_MAX_SUBSTEPS = 64  # RK4 steps per control period the default experiment takes at most
DEFAULT_OFFSET = 0.1  # [rad] start of a revolute joint away from q_d(0)
DEFAULT_OFFSET_M = 0.02  # [m] ... of a prismatic joint, at most a tenth of its range


def default_trajectory(robot: Robot, scale: float = 1.0) -> RampedSinusoid:
    """A gentle ramped sinusoid about the arm's default posture, inside its limits.

    Per joint: amplitude min(0.3, range to the nearer limit / 4) rad (0.3 rad for full-circle
    joints), frequency 0.8, 1.2 or 1.6 rad/s (cycling over the joints), lowered so the peak speed
    stays under a quarter of the velocity limit, and a ramp a = 2 1/s^3 so it starts at rest.
    """
    c = robot.default_posture()
    room = np.minimum(c - robot.lower, robot.upper - c)
    amp = np.where(robot.full_circle | ~np.isfinite(room), 0.3, np.minimum(0.3, 0.25 * room))
    amp = np.maximum(amp, 0.0) * scale
    omega = np.array([0.8 + 0.4 * (i % 3) for i in range(robot.nv)]) * scale
    vmax = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, np.inf)
    peak = 1.5 * amp * omega  # ramp-in overshoot included
    omega = np.where(peak > 0.25 * vmax, omega * 0.25 * vmax / np.maximum(peak, 1e-300), omega)
    return RampedSinusoid(offset=c, ramp=0.0, amplitude=amp, omega=omega, rate=2.0)


def effective_inertia(robot: Robot, trajectory: Trajectory, duration: float,
                      samples: int = 64) -> np.ndarray:
    """Per joint, the smallest effective inertia 1 / (M^-1)_ii over the trajectory [kg.m^2 or
    kg]: what a joint's feedback accelerates when the other joints move freely (at most M_ii,
    and up to thousands of times smaller on long chains)."""
    t = np.linspace(0.0, duration, samples)
    qd, _, _ = trajectory.evaluate_many(t)
    configs = [robot.default_posture(), *qd]
    inv = [np.diag(np.linalg.inv(mass_matrix(robot, robot.configuration(q)))) for q in configs]
    return 1.0 / np.max(np.array(inv), axis=0)


def default_gains(robot: Robot, trajectory: Trajectory, duration: float,
                  saturation_p: float = math.pi / 2, *, rate: float = 1000.0,
                  mb: Any = None, coulomb: bool = False) -> Gains:
    """Gains from the arm's limits and its effective inertia (docs/default_gains.md).

    Per joint the feedback gets 80 % of the torque the certified feedforward bound leaves under
    (1 - 0.1) tau_M, shaped for a damping ratio 0.8 on the joint's smallest effective inertia m_i
    over the trajectory (:func:`effective_inertia`) counting its friction f_vi (k_d = 2 0.8
    sqrt(k_p m_i) - f_vi, at least 0.02 k_p), with k_p <= 30^2 m_i + 30 f_vi; K_e = K_xi = 1 and
    U = 20 sqrt(k_p / m_i) clipped to [50, 300] 1/s. The sampled loop at ``rate`` [Hz] is kept
    well inside its stability margin: the stiffness the feedback shows at high frequency,
    k_p + k_d U (the filter passes xi = U e there), is at most m_i (0.2 rate)^2, i.e. its
    natural frequency at most 0.2 rad per control period; larger gains are scaled down.

    ``mb``: the model bounds to certify with (:func:`~boundtrack.analysis.certificate.
    model_bounds`; default: over all configurations). ``coulomb``: the law compensates the
    arm's dry friction, which the feedforward bound then counts. Raises :class:`CheckFailed`
    saying what takes the torque when the feedforward bound leaves none for feedback.
    """
    ff, mb, _ = feedforward_bound(robot, trajectory, duration, mb=mb, coulomb=coulomb)
    room = (1.0 - DEFAULT_MARGIN) * robot.effort_limit - ff
    if np.any(room <= 0):
        terms = feedforward_terms(robot, trajectory, duration, mb)
        raise CheckFailed(
            "no default gains for the default trajectory: " + explain_no_room(
                robot, terms, ff, (1.0 - DEFAULT_MARGIN) * robot.effort_limit, mb.region,
                DEFAULT_MARGIN)
        )
    S = DEFAULT_FEEDBACK_SHARE * room / saturation_p  # k_p + k_d [N.m]
    m = effective_inertia(robot, trajectory, duration)
    fv, z, w_max = robot.friction, DEFAULT_DAMPING, DEFAULT_MAX_OMEGA

    def kd_of(kp: np.ndarray) -> np.ndarray:
        # damping 2 z sqrt(k_p m), of which the joint's friction already gives f_v
        return np.maximum(2 * z * np.sqrt(kp * m) - fv, 0.02 * kp)

    lo, hi = np.zeros_like(S), S.copy()
    for _ in range(60):  # largest k_p with k_p + k_d(k_p) <= S (monotone in k_p)
        mid = 0.5 * (lo + hi)
        ok = mid + kd_of(mid) <= S
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    kp = np.minimum(lo, m * w_max**2 + fv * w_max)
    kd = kd_of(kp)
    u = np.clip(20.0 * np.sqrt(kp / m), 50.0, 300.0)
    stiff = m * (DEFAULT_STEP_ANGLE * rate) ** 2  # the sampled loop's stiffness ceiling
    scale = np.minimum(1.0, stiff / (kp + kd * u))
    return Gains.for_robot(robot, kp=kp * scale, kd=kd * scale, ke=1.0, kxi=1.0, u=u)


def default_experiment(name_or_robot: str | Robot, duration: float = 10.0, *,
                       effort_limit: object = None,
                       within_limits: bool | None = None,
                       lock: dict[str, float] | None = None,
                       compensate_coulomb: bool = False, for_runs: bool = True) -> Experiment:
    """A sensible experiment for any arm, from its limits alone (``track --robot NAME``).

    ``effort_limit`` (with a name) overrides tau_M as in :func:`~boundtrack.model.load.load_urdf`
    [N.m or N]: a number, one per joint or a {joint: value} table (joints left out keep their
    URDF limit); it is kept in the experiment's [robot] table. ``within_limits``: certify the
    gains over the joint-limit box (True), over all configurations (False), or (None) over all
    configurations unless that leaves no torque for feedback even at 1/32 of the speed, then
    within the limits, saying so in :attr:`Experiment.region_note`. ``lock`` (with a name):
    joints {joint: value [rad or m]} held fixed besides those the arm locks by default (the
    Panda's fingers); kept in the [robot] table's locked_joints. ``compensate_coulomb``: the
    law adds the arm's dry friction to its feedforward (the gains leave room for it).

    The trajectory is :func:`default_trajectory` (slowed down if the feedforward would leave no
    room), gains :func:`default_gains` (certified with a 10 % margin), the arm starts
    :func:`default_offset` from q_d(0) (0.1 rad on revolute joints, min(0.02 m, a tenth of the
    range) on prismatic ones, toward the middle of the range), at rest, with the filter in
    steady state; 1 kHz sampled-data control, with the RK4 substeps :func:`default_substeps`
    gives for the friction of light joints (at most 64; a joint that needs more is refused with
    a :class:`~boundtrack.errors.ModelError` saying how to lock it or lower its friction).
    ``for_runs=False`` (``certify``, which runs nothing) takes the substeps needed without that
    cap: the certificate does not depend on them.
    """
    if within_limits not in (None, True, False):  # 1 and 0 are equal to True and False
        raise InputError(f"within_limits must be True, False or None (the default: within the "
                         f"limits only where all configurations leave no room), got "
                         f"{within_limits!r}")
    override: dict[str, Any] = {} if effort_limit is None else {"effort_limit": effort_limit}
    if lock:
        if not isinstance(name_or_robot, str):
            raise InputError("lock= goes with an arm's name; load the Robot with locked_joints")
        override["locked_joints"] = default_locks(name_or_robot) | dict(lock)
    if override and not isinstance(name_or_robot, str):
        raise InputError("effort_limit= goes with an arm's name; a Robot has its limits already")
    robot = resolve(name_or_robot, **override) if isinstance(name_or_robot, str) else name_or_robot
    tr, gains, box, note = _default_setting(robot, duration, within_limits, compensate_coulomb)
    check_limits(robot, tr, duration)
    qd0 = tr.evaluate(0.0)[0]
    c, d = robot.default_posture(), default_offset(robot)
    step = np.where(qd0 + d <= robot.upper, d, -d)
    step = np.where((qd0 - d >= robot.lower) & (c <= qd0), -d, step)
    q0 = np.clip(qd0 + step, robot.lower, robot.upper)
    # an arm given by name is written by name; by a URDF path (or as a Robot), by its file
    by_name = isinstance(name_or_robot, str) and is_robot_name(name_or_robot)
    source = Path(robot.source)
    spec = ({"name": robot.name} if by_name
            else {"path": str(source.resolve()) if source.is_file() else robot.source})
    if robot.locked_joints:
        spec["locked_joints"] = dict(robot.locked_joints)
    spec.update(override)
    substeps = default_substeps(robot, tr, duration, spec=spec, capped=for_runs)
    return Experiment(
        robot=robot, trajectory=tr, gains=gains, compensate_coulomb=compensate_coulomb,
        duration=duration, q0=q0, v0=None,
        filter_init="steady", clip=False, mode="sampled", rate=DEFAULT_RATE, substeps=substeps,
        margin=DEFAULT_MARGIN, name=robot.name, robot_spec=spec,
        trajectory_spec=_trajectory_spec(tr), source=f"default experiment for {robot.name}",
        within_limits=box, region_note=note,
    )


def default_offset(robot: Robot) -> np.ndarray:
    """Per joint, how far the default experiment starts from q_d(0), in the joint's own unit:
    0.1 rad on revolute (and continuous) joints, min(0.02 m, a tenth of the range) on prismatic
    ones (a SCARA's 0.2 m quill starts 0.02 m off, not 0.1 m)."""
    span = robot.upper - robot.lower
    linear = np.minimum(DEFAULT_OFFSET_M, np.where(np.isfinite(span), 0.1 * span, np.inf))
    return np.where(robot.revolute, DEFAULT_OFFSET, linear)


def default_substeps(robot: Robot, trajectory: Trajectory, duration: float, *,
                     rate: float = DEFAULT_RATE, spec: dict[str, Any] | None = None,
                     capped: bool = True) -> int:
    """RK4 steps per control period at ``rate`` [Hz] that keep every joint's friction pole
    inside RK4's accurate region: f_vi / m_i h <= 0.5 with h = 1 / (rate substeps) and m_i the
    joint's smallest effective inertia over the trajectory (:func:`effective_inertia`, the
    inertia its friction decelerates when the other joints move freely; below M_ii).

    At most :data:`DEFAULT_MAX_SUBSTEPS` (64): a joint that needs more (a light wrist roll with
    a large damping) would make a run take minutes, so it raises :class:`ModelError` naming the
    joint, its f_v / m and what to do. ``spec`` (the experiment's [robot] table) shapes the
    experiment file the message proposes. ``capped=False``: no such cap, only that of
    :data:`~boundtrack._checks.MAX_SUBSTEPS` (for an experiment that is not run).
    """
    m = effective_inertia(robot, trajectory, duration)
    pole = robot.friction / m  # [1/s]
    need = np.maximum(1, np.ceil(pole / (DEFAULT_POLE_STEP * rate))).astype(int)
    if not capped:
        return int(min(need.max(), MAX_SUBSTEPS))
    if np.all(need <= DEFAULT_MAX_SUBSTEPS):
        return int(need.max())
    raise ModelError(_too_stiff_message(robot, m, pole, need, rate, spec))


def _too_stiff_message(robot: Robot, m: np.ndarray, pole: np.ndarray, need: np.ndarray,
                       rate: float, spec: dict[str, Any] | None) -> str:
    """What :func:`default_substeps` says of the joints that need more than 64 substeps: each
    joint's pole, then an experiment file that locks them and friction values that would do."""
    bad = [int(i) for i in np.argsort(-pole) if need[i] > DEFAULT_MAX_SUBSTEPS]
    fv_max = DEFAULT_POLE_STEP * DEFAULT_MAX_SUBSTEPS * rate * m  # friction 64 substeps follow
    parts = []
    for i in bad:
        mass = "kg.m^2" if robot.revolute[i] else "kg"
        parts.append(
            f"joint {robot.joint_names[i]!r}: friction f_v = {robot.friction[i]:.4g} "
            f"{robot.friction_units[i]} on an effective inertia m = {m[i]:.4g} {mass} is a pole "
            f"f_v / m = {pole[i]:.4g} 1/s, which needs {need[i]} RK4 substeps per control "
            f"period at {rate:g} Hz (f_v / m h <= {DEFAULT_POLE_STEP:g})")
    table = dict(spec or {"path": robot.source})
    head = "[robot]\n" + "\n".join(_toml_line(k, table[k]) for k in ("name", "path") if k in table)
    own = dict(table.get("locked_joints", {}))
    hold = robot.default_posture()
    locked = own | {robot.joint_names[i]: float(hold[i]) for i in bad}
    fv = {j: float(x) for j, x in zip(robot.joint_names, robot.friction)}  # a table names all
    fv.update({robot.joint_names[i]: _round_down(fv_max[i]) for i in bad})
    units = sorted({robot.friction_units[i] for i in bad})
    return (
        f"the default experiment takes at most {DEFAULT_MAX_SUBSTEPS} RK4 substeps per control "
        "period, so that a run does not take minutes: " + "; ".join(parts) + ". What to do, in "
        "an experiment file run with boundtrack track FILE: lock the joint (held at its default "
        f"posture) with\n{head}\n{_toml_line('locked_joints', locked)}\nor give it less "
        f"friction, at most what {DEFAULT_MAX_SUBSTEPS} substeps follow [{' or '.join(units)}], "
        "with\n" + head + "\n" + (_toml_line("locked_joints", own) + "\n" if own else "")
        + _toml_line("friction", fv)
    )


def _round_down(x: float, digits: int = 3) -> float:
    """``x`` > 0 rounded down to ``digits`` significant digits, strictly below ``x`` (a friction
    it proposes needs fewer substeps than the limit, also after rounding)."""
    x *= 1.0 - 1e-9
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return float(f"{math.floor(x / scale) * scale:.{digits}g}")


def _toml_line(key: str, value: Any) -> str:
    """``key = value`` as one TOML line, a mapping as an inline table."""
    if isinstance(value, dict):
        pairs = ", ".join(_toml_line(k, v) for k, v in value.items())
        return dumps({key: 0}).strip()[: -len("0")] + "{ " + pairs + " }"
    return dumps({key: value}).strip()


def _default_setting(robot: Robot, duration: float, within_limits: bool | None,
                     coulomb: bool = False) -> tuple[RampedSinusoid, Gains, bool, str]:
    """(trajectory, gains, certified within the limits?, why) of :func:`default_experiment`:
    the default trajectory, slowed down by halves (up to 32x) until :func:`default_gains` finds
    room, certified over all configurations, else (``within_limits`` None) within the limits."""
    regions = [False, True] if within_limits is None else [bool(within_limits)]
    failures: dict[bool, CheckFailed] = {}  # per region, at the slowest speed tried
    for box in regions:
        mb = model_bounds(robot, within_limits=box)
        for k in range(6):
            tr = default_trajectory(robot, 0.5**k)
            try:
                gains = default_gains(robot, tr, duration, mb=mb, coulomb=coulomb)
            except CheckFailed as exc:
                failures[box] = exc
                continue
            note = ""
            if box and within_limits is None:
                why = str(failures[False]).split("leaves no torque for feedback: ", 1)[-1]
                note = ("over all configurations the feedforward bound leaves no torque for "
                        "feedback even at 1/32 of the default speed: "
                        + why.split(". What would help", 1)[0])
            return tr, gains, box, note
    raise CheckFailed("even at 1/32 of the default speed, " + str(failures[regions[-1]]))
