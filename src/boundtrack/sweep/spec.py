"""Sweep files (TOML) and the members they stand for.

A sweep file fixes a setting and names the parameters that vary. Its tables (every key is
checked; an unknown one is rejected with the valid ones listed):

``[sweep]``
    ``name``, ``samples`` (random draws per grid point, default 1), ``seed``, ``batch_size``
    (members per task, default 8).
``[setup]``
    The setting, in an experiment file's words (:mod:`boundtrack.experiment.config`):
    ``[setup.robot]`` as an experiment's ``[robot]`` (``name`` from ``boundtrack robots`` or
    ``path`` to a URDF relative to the sweep file; ``locked_joints``, ``effort_limit`` [N.m],
    ``friction`` [N.m.s/rad] (the nominal F_v), ``package_dirs``); ``trajectory`` as an
    experiment's ``[trajectory]`` (``type`` from
    :data:`boundtrack.control.trajectories.TRAJECTORIES`, default ``"paper"``, and that family's
    parameters in SI units; a spline may read ``csv = "file.csv"`` with ``unit``); ``duration``
    [s]; ``mode`` (``"sampled"``, the default: the controller runs at ``rate`` with zero-order
    hold; or ``"continuous"``); ``[setup.initial] filter`` (``"zero"`` or ``"steady"``); ``clip``
    (clip the applied torque at tau_M, default false). Then the sweep's own: ``model_error``
    (``"plant"``, the default: the plant is perturbed and the controller believes the nominal
    model; ``"controller"``: the reverse), ``payload_frame`` (default ``tool0``, ``tool``, else
    the last body), ``payload_radius`` [m] (0: a point mass), ``band`` [rad] (the adjusting-time
    band of revolute joints, default the paper's 0.02 deg; prismatic joints keep 0.1 mm). Older
    files' ``robot = "name or path"``, ``simulation``, ``filter_init`` and ``locked_joints`` /
    ``effort_limit`` / ``friction`` directly in ``[setup]`` are still read, with a
    FutureWarning naming the new key.
``[base]``
    The value of every member parameter when it is not varied; a sub-table
    named after a controller (``[base.liu_zhu]``) overrides values for that controller only. A gain
    may name another gain to follow it: ``kxi = "ke"`` (the paper's K_xi = K_e).
``[grid]``
    ``parameter = [values]``: the members are the Cartesian product of these lists, in the file's
    order (the first list varies slowest). Per joint or per link: ``[grid.ke] joint1 = [1, 2, 3]``.
``[random]``
    ``parameter = {uniform = [lo, hi]}``, ``{loguniform = [lo, hi]}``, ``{normal = [mean, sd]}`` or
    ``{choice = [...]}``: ``samples`` draws at every grid point. A distribution on a per-joint or
    per-link parameter draws each joint (link) independently. Draw ``s`` is the same at every grid
    point (common random numbers), so controllers and gains are compared on the same plants.
``[report]``
    ``heatmap = [x, y]`` (two axes for the RMS heatmap; default: the first two numeric grid axes),
    ``best`` (how many settings the summary lists, default 5).

Member parameters (:data:`PARAMETERS`; per joint: a number for all joints, a list, or
``{joint = value}``; per link: the same over the moving links, named by their first body frame):

==================  =========  ====================================================  ==========
name                per        meaning [unit]                                        default
==================  =========  ====================================================  ==========
controller                     a name of :data:`boundtrack.CONTROLLERS`              liu_zhu
kp, kd              joint      K_p, K_d [N.m], > 0                                   (required)
ke, kxi             joint      K_e [1/rad], K_xi [s/rad], >= 1; or another gain's    1
                               name to follow it
u                   joint      filter gain U [1/s], > 0                              500
kp_scale ... u_scale           factor on that gain, > 0                              1
q0 / e0             joint      q(0) [rad] / e(0) = q_d(0) - q(0) [rad]               q0 = 0
e0_scale                       factor on e(0)                                        1
mass_error          link       relative error of the mass (0.2: +20 %), > -1         0
inertia_error       link       relative error of the rotational inertia, > -1        0
friction_error      joint      relative error of F_v, > -1                           0
payload                        point mass (or sphere) at the tool [kg], >= 0         0
encoder_counts                 encoder resolution [counts/rev] (0: exact)            0
noise                          std. dev. of Gaussian noise on the measured q [rad]   0
rate                           control rate [Hz]                                     1000
==================  =========  ====================================================  ==========

Units are SI and radians throughout, as everywhere in boundtrack. The encoder's counts per
revolution and the noise in rad read the revolute joints; a prismatic joint (in m) is read
exactly.
"""

from __future__ import annotations

import math
import warnings
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path

import numpy as np

from .._checks import MAX_SUBSTEPS, check_keys, check_number, check_substeps, joint_vector
from .._io import user_path
from ..analysis.metrics import PAPER_BAND
from ..control.law import CONTROLLERS, GAIN_UNITS, Gains, get_controller_spec
from ..control.trajectories import TRAJECTORIES
from ..errors import ConfigError, GainError, InputError, UnknownNameError
from ..experiment.config import (
    clip_from,
    initial_filter,
    mode_from,
    read_toml,
    robot_arguments,
    trajectory_from_dict,
)
from ..sim.budget import check_samples
from .inputs import Inputs, fingerprint_of, sweep_inputs

GAINS = tuple(GAIN_UNITS)  # kp, kd, ke, kxi, u


#: Largest plant integration step [s]: periods longer than this are split into RK4 substeps.
MAX_SUBSTEP = 1e-3


def substeps_for(rate: float, max_substep: float = MAX_SUBSTEP) -> int:
    """RK4 steps per control period 1/rate [s] so that none is longer than ``max_substep``."""
    return max(1, math.ceil(1.0 / (rate * max_substep) - 1e-9))


#: The largest whole number a sweep takes ([sweep] samples, encoder_counts): 2**53, the last
#: integer a float holds exactly (a member index, a count stored in the table's int64).
MAX_COUNT = 2**53


@dataclass(frozen=True)
class Parameter:
    """A member parameter: its kind, unit, default and the values it admits."""

    name: str
    #: "controller", "joint" (one value per joint), "link" (per moving body), "scalar", "count"
    kind: str
    unit: str
    meaning: str
    default: object
    lower: float | None = None
    strict: bool = False

    def check(self, value: float, where: str, label: str | None = None) -> None:
        """Raise :class:`ConfigError` when ``value`` is outside what the parameter admits.

        ``label`` names the value in the message (default: the parameter's name).
        """
        label = label or self.name
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {label} is {value}; it must be a finite number")
        if self.kind == "count" and value > MAX_COUNT:
            raise ConfigError(f"{where}: {label} = {value:.3g} {self.unit}; {self.meaning} must "
                              f"be at most {MAX_COUNT:,}")
        if self.lower is not None:
            bad = value <= self.lower if self.strict else value < self.lower
            if bad:
                rel = ">" if self.strict else ">="
                raise ConfigError(
                    f"{where}: {label} = {value:g} {self.unit}; {self.meaning} must be "
                    f"{rel} {self.lower:g}"
                )


def _params() -> dict[str, Parameter]:
    p = [Parameter("controller", "controller", "", "controller name", "liu_zhu")]
    p += [
        Parameter("kp", "joint", "N.m", "the proportional gain K_p", None, 0.0, True),
        Parameter("kd", "joint", "N.m", "the derivative gain K_d", None, 0.0, True),
        Parameter("ke", "joint", "1/rad", "the error gain K_e", 1.0, 1.0),
        Parameter("kxi", "joint", "s/rad", "the error gain K_xi", 1.0, 1.0),
        Parameter("u", "joint", "1/s", "the filter gain U", 500.0, 0.0, True),
    ]
    p += [
        Parameter(f"{g}_scale", "scalar", "", f"the factor on {g}", 1.0, 0.0, True) for g in GAINS
    ]
    p += [
        Parameter("q0", "joint", "rad", "the initial configuration q(0)", 0.0),
        Parameter("e0", "joint", "rad", "the initial error e(0) = q_d(0) - q(0)", None),
        Parameter("e0_scale", "scalar", "", "the factor on e(0)", 1.0),
        Parameter("mass_error", "link", "", "the relative error of a link's mass", 0.0, -1.0, True),
        Parameter(
            "inertia_error", "link", "", "the relative error of a link's inertia", 0.0, -1.0, True
        ),
        Parameter(
            "friction_error", "joint", "", "the relative error of a joint's F_v", 0.0, -1.0, True
        ),
        Parameter("payload", "scalar", "kg", "the payload mass at the tool", 0.0, 0.0),
        Parameter(
            "encoder_counts", "count", "counts/rev", "the encoder resolution (0: exact)", 0, 0.0
        ),
        Parameter("noise", "scalar", "rad", "the std. dev. of the noise on measured q", 0.0, 0.0),
        Parameter("rate", "scalar", "Hz", "the control rate", 1000.0, 0.0, True),
    ]
    return {x.name: x for x in p}


#: Every member parameter, by name.
PARAMETERS: dict[str, Parameter] = _params()
#: Parameters that only the sampled-data simulation honours (continuous time has one model and
#: reads q exactly): name -> the value that means "none".
SAMPLED_ONLY = {
    "encoder_counts": 0,
    "noise": 0.0,
    "rate": None,
    "mass_error": 0.0,
    "inertia_error": 0.0,
    "friction_error": 0.0,
    "payload": 0.0,
}

SECTIONS = ("sweep", "setup", "base", "grid", "random", "report")
SWEEP_KEYS = ("name", "samples", "seed", "batch_size")
#: Keys of [setup]: the experiment file's spelling for what the two share (``robot``,
#: ``trajectory``, ``duration``, ``mode``, ``clip``, ``initial``), then the sweep's own.
SETUP_KEYS = (
    "robot",
    "trajectory",
    "duration",
    "mode",
    "clip",
    "initial",
    "model_error",
    "payload_frame",
    "payload_radius",
    "band",
    "substeps",
)
#: Keys of [setup] that older sweep files spell differently: old key -> the key that replaced it
#: ("robot.name": a key of the [setup.robot] table). They are still read, with a FutureWarning.
RENAMED_SETUP_KEYS = {
    "simulation": "mode",
    "filter_init": "initial.filter",
    "locked_joints": "robot.locked_joints",
    "effort_limit": "robot.effort_limit",
    "friction": "robot.friction",
}
REPORT_KEYS = ("heatmap", "best")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice")
MODEL_ERROR_SIDES = ("plant", "controller")


def _number(
    where: str, value: object, integer: bool = False, unit: str = "", **bounds: float
) -> float:
    """A finite number [``unit``] (a whole one when ``integer``) set at ``where``, within
    ``bounds`` (``lower``, ``strict``: see :func:`~boundtrack._checks.check_number`)."""
    return check_number(value, where, unit, integer=integer, error=ConfigError, **bounds)  # type: ignore[arg-type]


def make_trajectory_table(table: dict[str, object], robot: object, where: str):  # type: ignore[no-untyped-def]
    """The trajectory of a ``[setup] trajectory`` table, read as an experiment file's
    ``[trajectory]`` (:mod:`boundtrack.experiment.config`: any family of
    :data:`~boundtrack.control.trajectories.TRAJECTORIES`, a spline from ``csv`` with ``unit``)."""
    return trajectory_from_dict(dict(table), robot, f"{where} trajectory", Path("."))  # type: ignore[arg-type]


@dataclass(frozen=True)
class Axis:
    """One varied parameter (or one joint's / link's component of it): its values or law."""

    name: str  # "ke", "ke.joint1", "mass_error.link2", "controller", ...
    param: str
    component: str | None  # joint or link name, or None for the whole parameter
    values: tuple[object, ...] = ()  # grid values
    law: str | None = None  # random: one of DISTRIBUTIONS
    args: tuple[object, ...] = ()

    @property
    def is_random(self) -> bool:
        return self.law is not None

    def draw(self, rng: np.random.Generator, size: int | None) -> object:
        """One draw (``size`` None) or ``size`` independent draws."""
        a = self.args
        if self.law == "uniform":
            return rng.uniform(float(a[0]), float(a[1]), size)  # type: ignore[arg-type]
        if self.law == "loguniform":
            lo, hi = math.log(float(a[0])), math.log(float(a[1]))  # type: ignore[arg-type]
            return np.exp(rng.uniform(lo, hi, size))
        if self.law == "normal":
            return rng.normal(float(a[0]), float(a[1]), size)  # type: ignore[arg-type]
        idx = rng.integers(0, len(a), size)
        if size is None:
            return a[int(idx)]
        return np.array([a[int(i)] for i in idx], dtype=float)


@dataclass(frozen=True)
class Setup:
    """The fixed setting of a sweep (the ``[setup]`` table, resolved).

    ``robot`` is a catalog name or an absolute URDF path, ``robot_options`` the keyword
    arguments it is loaded with (``locked_joints``, ``effort_limit``, ``friction``,
    ``package_dirs`` of ``[setup.robot]``)."""

    robot: str
    robot_options: dict[str, object]
    trajectory: dict[str, object]
    duration: float
    mode: str
    filter_init: str
    clip: bool
    model_error: str
    payload_frame: str | None
    payload_radius: float
    band: float
    #: RK4 steps per control period of a sampled member; None: as many as the period (none
    #: longer than 1 ms) and the arm's viscous friction need (an experiment's default).
    substeps: int | None = None


@dataclass(frozen=True)
class Member:
    """One simulation of a sweep: every input resolved to concrete values (SI, radians).

    ``index`` is the member's place in the sweep (stable: the same file gives the same members);
    ``grid_index`` and ``sample`` locate it in the grid and among the random draws. Gains are per
    joint; ``mass_error`` and ``inertia_error`` per moving link (relative, 0.2 = +20 %),
    ``friction_error`` per joint. ``axes`` holds the varied values as the file gave them.
    """

    index: int
    grid_index: int
    sample: int
    controller: str
    gains: dict[str, np.ndarray]
    q0: np.ndarray
    e0: np.ndarray
    mass_error: np.ndarray
    inertia_error: np.ndarray
    friction_error: np.ndarray
    payload: float
    encoder_counts: int
    noise: float
    rate: float
    noise_seed: tuple[int, ...]
    axes: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file: the setting, the base values, the axes, and where it came from."""

    name: str
    samples: int
    seed: int
    batch_size: int
    setup: Setup
    base: dict[str, object]
    per_controller: dict[str, dict[str, object]]
    grid: tuple[Axis, ...]
    random: tuple[Axis, ...]
    heatmap: tuple[str, str] | None
    best: int
    raw: dict[str, object]
    path: str

    @property
    def axes(self) -> tuple[Axis, ...]:
        return self.grid + self.random

    @property
    def grid_size(self) -> int:
        return int(np.prod([len(a.values) for a in self.grid])) if self.grid else 1

    @property
    def size(self) -> int:
        """Number of members: grid points times samples."""
        return self.grid_size * self.samples

    def inputs(self) -> Inputs:
        """What the members' results depend on, read now: the sweep's tables, the contents of
        its URDF and CSV files, package versions (:func:`boundtrack.sweep.inputs.sweep_inputs`)."""
        return sweep_inputs(self)

    def fingerprint(self) -> str:
        """A hash of everything that decides the members and their results (:meth:`inputs`,
        file contents included, paths left out)."""
        return fingerprint_of(self.inputs())


# ---------------------------------------------------------------------------------------------
# parsing


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file (see the module docstring); errors name the key and the fix."""
    p = Path(path)
    raw = read_toml(p, "sweep")
    if "sweep" not in raw and "setup" not in raw and ("robot" in raw or "trajectory" in raw):
        raise ConfigError(f"{p} is an experiment file (it has [robot] / [trajectory]), not a "
                          f"sweep: run it with boundtrack track {p}")
    return parse_sweep(raw, base_dir=p.parent, path=str(p))


def parse_sweep(
    raw: dict[str, object], base_dir: str | Path = ".", path: str = "<sweep>"
) -> SweepSpec:
    """A :class:`SweepSpec` from a parsed TOML document; relative paths start at ``base_dir``."""
    where = path
    tables = _tables(raw, where)
    name, samples, seed, batch = _parse_sweep_table(tables["sweep"], path, where)
    setup = _parse_setup(tables["setup"], Path(base_dir), where)
    base, per_controller = _parse_base(tables["base"], where)
    grid = tuple(_parse_axes(tables["grid"], where, random=False))
    rand = tuple(_parse_axes(tables["random"], where, random=True))
    _check_axes(grid, rand, base, per_controller, setup, where)
    if samples > 1 and not rand and not _noisy(base, per_controller, grid):
        raise ConfigError(
            f"{where} [sweep] samples = {samples}, but nothing is random: every sample would be "
            "the same; add a [random] table or measurement noise, or set samples = 1"
        )
    heatmap, best = _parse_report(tables["report"], grid, where)
    return SweepSpec(
        name=name,
        samples=samples,
        seed=seed,
        batch_size=batch,
        setup=setup,
        base=base,
        per_controller=per_controller,
        grid=grid,
        random=rand,
        heatmap=heatmap,
        best=best,
        raw=raw,
        path=path,
    )


def _tables(raw: dict[str, object], where: str) -> dict[str, dict[str, object]]:
    """The document's sections, each a table (missing ones empty)."""
    check_keys(raw, SECTIONS, where, error=ConfigError)
    tables = {}
    for sec in SECTIONS:
        t = raw.get(sec, {})
        if not isinstance(t, dict):
            raise ConfigError(f"{where}: [{sec}] must be a table, got {t!r}")
        tables[sec] = t
    return tables


def _parse_sweep_table(sw: dict[str, object], path: str, where: str) -> tuple[str, int, int, int]:
    """(name, samples, seed, batch_size) of the ``[sweep]`` table."""
    check_keys(sw, SWEEP_KEYS, f"{where} [sweep]", error=ConfigError)
    name = sw.get("name", Path(path).stem)
    if not isinstance(name, str):  # 5 or ["a"] would name the sweep and its folder "['a']"
        raise ConfigError(f'{where} [sweep] name must be a name in quotes (it names the sweep '
                          f'and its folder), such as name = "{Path(path).stem}"; got {name!r}')
    samples = int(_number(f"{where} [sweep] samples", sw.get("samples", 1), integer=True))
    seed = int(_number(f"{where} [sweep] seed", sw.get("seed", 0), integer=True))
    batch = int(_number(f"{where} [sweep] batch_size", sw.get("batch_size", 8), integer=True))
    if samples < 1:
        raise ConfigError(f"{where} [sweep] samples = {samples}; it must be >= 1")
    if samples > MAX_COUNT:
        raise ConfigError(f"{where} [sweep] samples = {samples:.3g}; it must be at most "
                          f"{MAX_COUNT:,} (and a sweep of over 1,000,000 members asks for --yes)")
    if seed < 0:
        raise ConfigError(f"{where} [sweep] seed = {seed}; it must be >= 0")
    if batch < 1:
        raise ConfigError(f"{where} [sweep] batch_size = {batch}; it must be >= 1")
    return name, samples, seed, batch


def _check_axes(
    grid: tuple[Axis, ...],
    rand: tuple[Axis, ...],
    base: dict[str, object],
    per_controller: dict[str, dict[str, object]],
    setup: Setup,
    where: str,
) -> None:
    """Each parameter varied once, consistent with [base], and only sampled-data parameters
    varied or set when the setup is sampled."""
    names = [a.name for a in grid + rand]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{where}: {', '.join(dup)} varied in both [grid] and [random]; keep one")
    for a in grid + rand:
        _check_axis_against(a, grid + rand, base, per_controller, where)
    if setup.mode != "continuous":
        return
    for a in grid + rand:
        if a.param in SAMPLED_ONLY:
            raise ConfigError(
                f'{where}: {a.name} needs [setup] mode = "sampled" (continuous time '
                "simulates one model and reads q exactly); set it or stop varying it"
            )
    for tab, label in [(base, "[base]")] + [(t, f"[base.{c}]") for c, t in per_controller.items()]:
        for key, none in SAMPLED_ONLY.items():
            if none is not None and key in tab and tab[key] != none:
                raise ConfigError(f'{where} {label} {key}: needs [setup] mode = "sampled"')


def _parse_report(
    rep: dict[str, object], grid: tuple[Axis, ...], where: str
) -> tuple[tuple[str, str] | None, int]:
    """(heatmap axes or None, best) of the ``[report]`` table."""
    check_keys(rep, REPORT_KEYS, f"{where} [report]", error=ConfigError)
    heat = rep.get("heatmap")
    heatmap = None
    if heat is not None:
        if not (
            isinstance(heat, list) and len(heat) == 2 and all(isinstance(h, str) for h in heat)
        ):
            raise ConfigError(f"{where} [report] heatmap must be two axis names, got {heat!r}")
        gnames = [a.name for a in grid]
        for h in heat:
            if h not in gnames:
                raise ConfigError(
                    f"{where} [report] heatmap: {h!r} is not a [grid] axis; grid axes: "
                    f"{', '.join(gnames) or '(none)'}"
                )
        heatmap = (heat[0], heat[1])
    best = int(_number(f"{where} [report] best", rep.get("best", 5), integer=True))
    if best < 1:
        raise ConfigError(f"{where} [report] best = {best}; it must be >= 1")
    return heatmap, best


def _noisy(
    base: dict[str, object], per: dict[str, dict[str, object]], grid: tuple[Axis, ...]
) -> bool:
    if float(base.get("noise", 0) or 0) > 0 or any(
        float(t.get("noise", 0) or 0) > 0 for t in per.values()
    ):
        return True
    return any(a.param == "noise" and any(float(v) > 0 for v in a.values) for a in grid)  # type: ignore[arg-type]


def _warn_renamed(where: str, old: str, new: str) -> None:
    warnings.warn(
        f"{where}: {old} is the old spelling; write {new}, as experiment files do (the old "
        "spelling is still read, for now)",
        FutureWarning,
        stacklevel=2,
    )


def _renamed_setup(t: dict[str, object], w: str, base_dir: Path) -> dict[str, object]:
    """``t`` with the keys of older sweep files (:data:`RENAMED_SETUP_KEYS`, ``robot =
    "name or path"``) moved where they are now, each said once with a FutureWarning."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in t.items()}
    robot = out.get("robot")
    if isinstance(robot, str) and robot:
        rp = Path(robot)
        key = "path" if rp.suffix.lower() == ".urdf" or "/" in robot or (
            base_dir / rp).is_file() else "name"
        _warn_renamed(w, f"robot = {robot!r}", f"[setup.robot] {key} = {robot!r}")
        out["robot"] = {key: robot}
    for old, new in RENAMED_SETUP_KEYS.items():
        if old not in out:
            continue
        table, _, key = new.rpartition(".")
        target = out.setdefault(table, {}) if table else out
        shown = f"[setup.{table}] {key}" if table else new
        if not isinstance(target, dict) or key in target:
            raise ConfigError(f"{w}: give {shown} only (the old {old} says the same)")
        _warn_renamed(w, old, shown)
        target[key] = out.pop(old)
    return out


def _setup_robot(t: dict[str, object], base_dir: Path, where: str) -> tuple[str, dict[str, object]]:
    """The arm of ``[setup.robot]`` (read as an experiment file's ``[robot]``): a catalog name,
    or an absolute URDF path (workers may run in another folder), and its load options."""
    table = t.get("robot")
    if not isinstance(table, dict):
        given = "is required" if table is None else f"must be a table, got {table!r}"
        raise ConfigError(
            f'{where} [setup]: robot {given}: [setup.robot] name = "ur5" (see boundtrack '
            'robots) or path = "arm.urdf"'
        )
    target, options = robot_arguments(table, where, base_dir, section="setup.robot")
    if "path" in table:
        target = str(Path(target).resolve())
    return target, options


def _setup_trajectory(t: dict[str, object], base_dir: Path, w: str) -> dict[str, object]:
    """The ``[setup] trajectory`` table, checked as far as it can be without the robot."""
    traj = t.get("trajectory", {"type": "paper"})
    if not isinstance(traj, dict):
        raise ConfigError(f'{w}: trajectory must be a table, e.g. {{type = "paper"}}')
    traj = dict(traj)
    traj.setdefault("type", "paper")
    if traj["type"] not in TRAJECTORIES:
        raise UnknownNameError(
            "trajectory type", str(traj["type"]), TRAJECTORIES, hint=f"It is set in {w} trajectory"
        )
    if isinstance(traj.get("csv"), str):  # workers may run elsewhere: the path, resolved
        traj["csv"] = str(user_path(traj["csv"], base_dir).resolve())
    if not (traj["type"] == "spline" and "csv" in traj):  # a CSV needs the robot's joints
        try:
            make_trajectory_table(traj, None, w)
        except ConfigError:
            raise  # it names the file and table already
        except InputError as exc:
            raise ConfigError(f"{w} trajectory: {exc}") from None
    return traj


def _setup_filter(t: dict[str, object], where: str) -> str:
    """``[setup.initial] filter``: the filter's start, "zero" or "steady"."""
    init = t.get("initial", {})
    if not isinstance(init, dict):
        raise ConfigError(f"{where} [setup]: initial must be a table, e.g. {{filter = \"zero\"}}")
    check_keys(init, ("filter",), where, section="setup.initial", error=ConfigError)
    return str(initial_filter(init.get("filter", "zero"), where, section="setup.initial"))


def _parse_setup(t: dict[str, object], base_dir: Path, where: str) -> Setup:
    w = f"{where} [setup]"
    check_keys({k: v for k, v in t.items() if k not in RENAMED_SETUP_KEYS}, SETUP_KEYS, w,
               error=ConfigError)
    t = _renamed_setup(t, w, base_dir)
    robot, options = _setup_robot(t, base_dir, where)
    side = t.get("model_error", "plant")
    if side not in MODEL_ERROR_SIDES:
        raise UnknownNameError(
            "model_error side", str(side), MODEL_ERROR_SIDES, hint=f"It is set in {w} model_error"
        )
    frame = t.get("payload_frame")
    if frame is not None and not isinstance(frame, str):
        raise ConfigError(f"{w}: payload_frame must be a frame name, got {frame!r}")
    return Setup(
        robot=robot,
        robot_options=options,
        trajectory=_setup_trajectory(t, base_dir, w),
        duration=_number(f"{w} duration", t.get("duration", 10.0), unit="s", lower=0.0,
                         strict=True),
        mode=mode_from(t.get("mode", "sampled"), w),
        filter_init=_setup_filter(t, where),
        clip=clip_from(t.get("clip", False), w),
        model_error=str(side),
        payload_frame=frame,
        payload_radius=_number(f"{w} payload_radius", t.get("payload_radius", 0.0), unit="m",
                               lower=0.0),
        band=_number(f"{w} band", t.get("band", PAPER_BAND), unit="rad", lower=0.0, strict=True),
        substeps=(None if t.get("substeps") is None else
                  check_substeps(t["substeps"], f"{w} substeps", error=ConfigError)),
    )


def _parse_value(param: Parameter, value: object, where: str, allow_tie: bool = True) -> object:
    """A base or grid value: checked for type (lengths are checked against the robot later)."""
    if param.kind == "controller":
        if value not in CONTROLLERS:
            raise UnknownNameError(
                "controller", str(value), CONTROLLERS, hint=f"It is set in {where}"
            )
        return value
    if isinstance(value, str):
        if allow_tie and param.name in GAINS and value in GAINS and value != param.name:
            return value
        hint = f"; or the name of another gain ({', '.join(GAINS)})" if param.name in GAINS else ""
        raise ConfigError(f"{where}: expected a number [{param.unit}]{hint}, got {value!r}")
    if param.kind in ("joint", "link"):
        if isinstance(value, dict):
            return {str(k): _number(f"{where}.{k}", v) for k, v in value.items()}
        if isinstance(value, list):
            return [_number(f"{where}[{i}]", v) for i, v in enumerate(value)]
        return _number(where, value)
    x = _number(where, value, integer=param.kind == "count")
    param.check(x, where)
    return int(x) if param.kind == "count" else x


def _parse_base(
    t: dict[str, object], where: str
) -> tuple[dict[str, object], dict[str, dict[str, object]]]:
    valid = list(PARAMETERS) + list(CONTROLLERS)
    check_keys(t, valid, f"{where} [base]", error=ConfigError)
    base: dict[str, object] = {}
    per: dict[str, dict[str, object]] = {}
    for key, value in t.items():
        if key in CONTROLLERS:
            if not isinstance(value, dict):
                raise ConfigError(f"{where} [base.{key}] must be a table of parameters")
            sub_valid = [k for k in PARAMETERS if k != "controller"]
            check_keys(value, sub_valid, f"{where} [base.{key}]", error=ConfigError)
            per[key] = {
                k: _parse_value(PARAMETERS[k], v, f"{where} [base.{key}] {k}")
                for k, v in value.items()
            }
        else:
            base[key] = _parse_value(PARAMETERS[key], value, f"{where} [base] {key}")
    for tab in [base] + list(per.values()):
        if "e0" in tab and "q0" in tab:
            raise ConfigError(f"{where} [base]: give q0 or e0, not both (e0 = q_d(0) - q0)")
    return base, per


def _parse_law(param: Parameter, value: object, where: str) -> tuple[str, tuple[object, ...]]:
    if not (isinstance(value, dict) and len(value) == 1):
        raise ConfigError(
            f"{where}: expected one distribution, e.g. {{uniform = [lo, hi]}}; known: "
            f"{', '.join(DISTRIBUTIONS)}"
        )
    ((law, args),) = value.items()
    if law not in DISTRIBUTIONS:
        raise UnknownNameError("distribution", law, DISTRIBUTIONS, hint=f"It is set in {where}")
    if not isinstance(args, list) or not args:
        raise ConfigError(f"{where}: {law} needs a list, e.g. {law} = [a, b]")
    if param.kind == "controller" and law != "choice":
        raise ConfigError(f"{where}: a controller can only be drawn by choice = [names]")
    if param.kind == "count" and law != "choice":
        raise ConfigError(f"{where}: {param.name} is an integer; draw it by choice = [values]")
    if law == "choice":
        return law, tuple(
            _parse_value(param, v, f"{where} choice[{i}]", allow_tie=False)
            for i, v in enumerate(args)
        )
    if len(args) != 2:
        raise ConfigError(f"{where}: {law} needs exactly two numbers, got {args!r}")
    a, b = (_number(f"{where} {law}[{i}]", v) for i, v in enumerate(args))
    if law in ("uniform", "loguniform") and not a < b:
        raise ConfigError(f"{where}: {law} = [{a:g}, {b:g}] needs lo < hi")
    if law == "loguniform" and a <= 0:
        raise ConfigError(f"{where}: loguniform needs lo > 0, got {a:g}")
    if law == "normal" and b < 0:
        raise ConfigError(f"{where}: normal = [mean, sd] needs sd >= 0, got {b:g}")
    if law in ("uniform", "loguniform") and param.kind != "controller":
        param.check(a, f"{where} (lower end)")
        param.check(b, f"{where} (upper end)")
    return law, (a, b)


def _parse_axes(t: dict[str, object], where: str, random: bool) -> Iterator[Axis]:
    sec = "random" if random else "grid"
    check_keys(t, list(PARAMETERS), f"{where} [{sec}]", error=ConfigError)
    for key, value in t.items():
        param = PARAMETERS[key]
        w = f"{where} [{sec}] {key}"
        is_component_table = (
            isinstance(value, dict)
            and param.kind in ("joint", "link")
            and (not random or not (len(value) == 1 and next(iter(value)) in DISTRIBUTIONS))
        )
        items = list(value.items()) if is_component_table else [(None, value)]  # type: ignore[union-attr]
        for comp, v in items:
            name = key if comp is None else f"{key}.{comp}"
            wc = w if comp is None else f"{w}.{comp}"
            if random:
                law, args = _parse_law(param, v, wc)
                yield Axis(name, key, comp, law=law, args=args)
            else:
                if not isinstance(v, list) or not v:
                    raise ConfigError(f"{wc}: a grid axis is a non-empty list of values")
                vals = tuple(
                    _parse_value(param, x, f"{wc}[{i}]", allow_tie=False) for i, x in enumerate(v)
                )
                if comp is not None and any(not isinstance(x, float) for x in vals):
                    raise ConfigError(f"{wc}: one joint's (link's) axis takes numbers")
                numbers = [isinstance(x, float) for x in vals]
                if param.kind in ("joint", "link") and any(numbers) and not all(numbers):
                    noun = param.kind
                    raise ConfigError(
                        f"{wc}: mixes numbers (one for every {noun}) with per-{noun} lists or "
                        f"tables; give every value the same way, e.g. all as lists "
                        f"[[0.1, 0.2], [0.5, 0.5]] (the table's {key} column is one or the other)"
                    )
                yield Axis(name, key, comp, values=vals)


def _check_axis_against(
    a: Axis,
    axes: tuple[Axis, ...],
    base: dict[str, object],
    per: dict[str, dict[str, object]],
    where: str,
) -> None:
    for tab, label in [(base, "[base]")] + [(t, f"[base.{c}]") for c, t in per.items()]:
        if isinstance(tab.get(a.param), str) and a.param in GAINS:
            raise ConfigError(
                f"{where}: {a.name} is varied but {label} ties {a.param} = {tab[a.param]!r}; "
                "vary the gain it follows instead"
            )
    if a.component is None and any(b.param == a.param and b.component for b in axes):
        raise ConfigError(f"{where}: {a.param} is varied as a whole and per joint; vary it one way")
    if a.param == "q0":
        raise ConfigError(f"{where}: vary the initial error e0 (or e0_scale), not q0")


# ---------------------------------------------------------------------------------------------
# members


def _stream(seed: int, sample: int, name: str) -> np.random.Generator:
    """The random stream of one axis at one sample: independent of every other axis."""
    return np.random.default_rng([seed, sample, zlib.crc32(name.encode())])


def iter_grid(spec: SweepSpec) -> Iterator[tuple[int, dict[str, object]]]:
    """(grid_index, {axis: value}) over the grid, the first axis varying slowest."""
    if not spec.grid:
        yield 0, {}
        return
    for gi, combo in enumerate(product(*(a.values for a in spec.grid))):
        yield gi, {a.name: v for a, v in zip(spec.grid, combo)}


class MemberFactory:
    """Builds the members of a sweep for one robot (joint and link names, q_d(0), and the
    joint limits q(0) must keep to: (lower, upper, units), [rad or m])."""

    def __init__(self, spec: SweepSpec, joints: list[str], links: list[str], qd0: np.ndarray,
                 limits: tuple[np.ndarray, np.ndarray, list[str]] | None = None,
                 check_plant: Callable[[np.ndarray, float, str], None] | None = None):
        self.spec = spec
        #: (q0 [rad or m], rate [Hz], where) -> None, raising ConfigError when the plant cannot
        #: be integrated from q0 at that rate (its dry friction); checked once per rate
        self.check_plant = check_plant
        self.joints = joints
        self.links = links
        self.qd0 = np.asarray(qd0, dtype=float)
        self.limits = limits
        self._checked_gains: set[tuple[object, ...]] = set()
        self._checked_rates: set[float] = set()
        for a in spec.axes:
            if a.component is None:
                continue
            names = joints if PARAMETERS[a.param].kind == "joint" else links
            if a.component not in names:
                kind = "joint" if PARAMETERS[a.param].kind == "joint" else "link"
                raise ConfigError(
                    f"{spec.path}: axis {a.name}: the robot has no {kind} {a.component!r}; "
                    f"{kind}s: {', '.join(names)}"
                )

    def names_for(self, param: str) -> list[str]:
        return self.joints if PARAMETERS[param].kind == "joint" else self.links

    def __len__(self) -> int:
        return self.spec.size

    def all(self) -> list[Member]:
        """Every member, in index order."""
        out = []
        s = self.spec.samples
        for gi, point in iter_grid(self.spec):
            for k in range(s):
                out.append(self.member(gi * s + k, gi, k, point))
        return out

    def member(self, index: int, grid_index: int, sample: int, point: dict[str, object]) -> Member:
        """Member ``index``: grid point ``point`` (its ``grid_index``), random draw ``sample``."""
        spec = self.spec
        axes_vals = self._axis_values(point, sample)
        varied = ", ".join(f"{k} = {_fmt(v)}" for k, v in axes_vals.items())
        where = f"{spec.path}: member {index}" + (f" ({varied})" if varied else "")
        controller = str(axes_vals.get("controller", spec.base.get("controller", "liu_zhu")))
        resolve = self._resolver(controller, axes_vals, where)
        gains = self._member_gains(resolve, controller, where)
        e0 = resolve("e0")
        if e0 is None:
            q0_base = resolve("q0")
            e0 = self.qd0 - np.asarray(q0_base, dtype=float)
        e0 = np.asarray(e0, dtype=float) * float(resolve("e0_scale"))  # type: ignore[arg-type]
        q0 = self.qd0 - e0
        self._check_start(q0, where)
        rate = float(resolve("rate"))  # type: ignore[arg-type]
        self._check_rate(rate, q0, where)
        counts = int(resolve("encoder_counts"))  # type: ignore[arg-type]
        return Member(
            index=index,
            grid_index=grid_index,
            sample=sample,
            controller=controller,
            gains=gains,
            q0=q0,
            e0=e0,
            mass_error=np.asarray(resolve("mass_error"), dtype=float),
            inertia_error=np.asarray(resolve("inertia_error"), dtype=float),
            friction_error=np.asarray(resolve("friction_error"), dtype=float),
            payload=float(resolve("payload")),  # type: ignore[arg-type]
            encoder_counts=counts,
            noise=float(resolve("noise")),  # type: ignore[arg-type]
            rate=rate,
            noise_seed=(spec.seed, sample, zlib.crc32(b"noise")),
            axes=axes_vals,
        )

    def _check_start(self, q0: np.ndarray, where: str) -> None:
        """ConfigError naming the first joint whose q(0) = q_d(0) - e0 is outside its limits."""
        if self.limits is None:
            return
        lower, upper, units = self.limits
        for i in np.flatnonzero(~((lower <= q0) & (q0 <= upper))):
            u = units[i]
            raise ConfigError(
                f"{where}: q(0) = q_d(0) - e0 of joint {self.joints[i]!r} is {q0[i]:.4g} {u} "
                f"(q_d(0) = {self.qd0[i]:.4g} {u}, e0 = {self.qd0[i] - q0[i]:.4g} {u}), outside "
                f"its limits [{lower[i]:.4g}, {upper[i]:.4g}] {u}; give it a smaller e0 (or "
                "e0_scale)"
            )

    def _check_rate(self, rate: float, q0: np.ndarray, where: str) -> None:
        """ConfigError when a sampled member's control rate [Hz] makes a run the simulators
        refuse: more RK4 substeps per period than they take, a run shorter than one period or
        too large to record, a dry friction the plant cannot integrate from ``q0`` (said before
        the sweep's folder is made, not by its first batch)."""
        if self.spec.setup.mode != "sampled" or rate in self._checked_rates:
            return
        substeps = substeps_for(rate)
        if substeps > MAX_SUBSTEPS and self.spec.setup.substeps is None:
            raise ConfigError(
                f"{where}: rate = {rate:g} Hz: its control period {1.0 / rate:g} s takes "
                f"{substeps:,} RK4 steps of at most {MAX_SUBSTEP:g} s, more than the "
                f"{MAX_SUBSTEPS} a period may take; give a rate of at least "
                f"{1.0 / (MAX_SUBSTEPS * MAX_SUBSTEP):g} Hz"
            )
        try:
            check_samples(self.spec.setup.duration, rate, len(self.joints))
        except InputError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if self.check_plant is not None:
            self.check_plant(q0, rate, where)
        self._checked_rates.add(rate)

    def _axis_values(self, point: dict[str, object], sample: int) -> dict[str, object]:
        """Every axis's value for one member: the grid point's, then draw ``sample`` of each
        random axis (a whole per-joint or per-link parameter drawn per component)."""
        spec = self.spec
        axes_vals: dict[str, object] = dict(point)
        for a in spec.random:
            kind = PARAMETERS[a.param].kind
            size = (
                len(self.names_for(a.param))
                if a.component is None and kind in ("joint", "link")
                else None
            )
            axes_vals[a.name] = a.draw(_stream(spec.seed, sample, a.name), size)
        return axes_vals

    def _resolver(
        self, controller: str, axes_vals: dict[str, object], where: str
    ) -> Callable[[str], np.ndarray | float | None]:
        """``resolve(param)``: a member's checked value of ``param``: its axis, else
        ``[base.<controller>]``, else ``[base]``, else the default (a gain tie stays a name)."""
        spec = self.spec
        layered = dict(spec.base)
        layered.update(spec.per_controller.get(controller, {}))
        whole = {a.param: axes_vals[a.name] for a in spec.axes if a.component is None}
        parts = [(a.param, a.component, axes_vals[a.name]) for a in spec.axes if a.component]

        def resolve(param: str) -> np.ndarray | float | None:
            p = PARAMETERS[param]
            value = whole.get(param, layered.get(param, p.default))
            if value is None or isinstance(value, str):
                return value  # type: ignore[return-value]
            if p.kind in ("joint", "link"):
                names = self.names_for(param)
                noun = "joint" if p.kind == "joint" else "moving link"
                vec = joint_vector(value, names, f"{where}: {param}", p.unit, error=ConfigError,
                                   noun=noun).copy()
                for prm, comp, v in parts:
                    if prm == param:
                        vec[names.index(comp)] = float(v)  # type: ignore[arg-type]
                for n, x in zip(names, vec):
                    p.check(float(x), where, f"{param}.{n}")
                return vec
            x = float(value)  # type: ignore[arg-type]
            p.check(x, where)
            return x

        return resolve

    def _member_gains(
        self, resolve: Callable[[str], object], controller: str, where: str
    ) -> dict[str, np.ndarray]:
        """The member's gains: ties followed (``kxi = "ke"``), scales applied, checked."""
        gains: dict[str, object] = {g: resolve(g) for g in GAINS}
        for g in GAINS:
            seen = [g]
            while isinstance(gains[g], str):
                target = str(gains[g])
                if target in seen:
                    raise ConfigError(
                        f"{where}: the gains {' -> '.join(seen + [target])} form a loop"
                    )
                seen.append(target)
                gains[g] = gains[target]
            if gains[g] is None:
                raise ConfigError(
                    f"{self.spec.path} [base]: {g} is required ({PARAMETERS[g].meaning} "
                    f"[{PARAMETERS[g].unit}], one value or one per joint)"
                )
        for g in GAINS:
            scale = resolve(f"{g}_scale")
            gains[g] = np.asarray(gains[g], dtype=float) * float(scale)  # type: ignore[arg-type]
        gains_arr = {g: np.asarray(v, dtype=float) for g, v in gains.items()}
        self._check_gains(controller, gains_arr, where)
        return gains_arr

    def _check_gains(self, controller: str, gains: dict[str, np.ndarray], where: str) -> None:
        key = (controller,) + tuple(tuple(v.tolist()) for v in gains.values())
        if key in self._checked_gains:
            return
        try:
            g = Gains.for_robot(self.joints, **{k: v for k, v in gains.items()})
            spec = get_controller_spec(controller)
            if spec.fixed_error_gain:
                for k in ("ke", "kxi"):
                    if not np.all(g.__dict__[k] == 1.0):
                        raise GainError(
                            k,
                            f"{controller} fixes the {GAIN_UNITS[k][0]} = 1; set it only for the "
                            f"controllers that take it ([base.liu_zhu] {k} = ...)",
                        )
        except (GainError, InputError) as exc:
            raise ConfigError(f"{where}: {exc}") from None
        self._checked_gains.add(key)


def _fmt(v: object) -> str:
    if isinstance(v, np.ndarray):
        return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


__all__ = [
    "PARAMETERS",
    "Axis",
    "Member",
    "MemberFactory",
    "Parameter",
    "Setup",
    "SweepSpec",
    "load_sweep",
    "parse_sweep",
]
