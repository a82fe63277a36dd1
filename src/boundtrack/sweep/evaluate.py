"""Members to results: simulate each member and score it, one call per batch.

:func:`evaluate_batch` is the unit of work a worker runs. :func:`simulate_member` is the
per-member reference path; every member's row holds its inputs (:func:`member_inputs`) and its
scores (:func:`score`):

- ``ok`` / ``message``: whether the run reached the end (a diverging run stops with its reason);
- ``rms.<joint>``, ``rms_norm`` [rad] (Eqs. (41)-(42)), ``adjust.<joint>`` [s] (settling into
  ``[setup] band``, 0.1 mm on prismatic joints: :func:`joint_bands`), ``overshoot.<joint>``,
  ``final_e.<joint>`` [rad], ``peak_tau.<joint>`` [N.m]:
  :mod:`boundtrack.analysis.metrics` on the true tracking error q_d - q (not the encoder's reading);
- ``peak_ratio``: max_i peak |tau_i| / tau_iM; ``limit_hit``: some joint's torque reached its
  limit tau_iM (with ``clip = false``, the default, this is a violation the actuator would have
  cut off); ``limit_joints``: how many joints did; ``limit_time`` [s]: how long some joint was at
  or above its limit;
- ``certified`` and ``bound.<joint>`` [N.m]: the a-priori bound of Eq. (16) for the model the
  controller believes, its gains and the trajectory, against tau_iM (see :mod:`.certificate`).

:func:`evaluate_batch` runs the members it can in lockstep on :mod:`boundtrack.sim.batch`;
``tests/test_sweep.py`` checks its rows equal the per-member ones.

Workers keep one context per sweep (the nominal robot, the trajectory, perturbed models and
certificates already built), so a batch pays for them once per process.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..analysis.metrics import PRISMATIC_BAND
from ..analysis.metrics import evaluate as evaluate_metrics
from ..control.law import Gains, TrackingController, make_controller
from ..control.trajectories import Trajectory, check_limits
from ..errors import ConfigError, InputError, ModelError, SimulationError, TrajectoryError
from ..experiment.config import default_substeps
from ..model.catalog import load_robot
from ..model.robot import Robot
from ..sim.batch import BatchMember, simulate_batch
from ..sim.continuous import simulate
from ..sim.plant import check_dry_friction
from ..sim.run import Run
from ..sim.sampled import simulate_sampled
from .certificate import feedforward_part, member_bound
from .inputs import Inputs, changes, fingerprint_of
from .perturb import Encoder, moving_links, perturbed_robot, tool_frame
from .spec import (
    GAINS,
    Member,
    MemberFactory,
    SweepSpec,
    make_trajectory_table,
    substeps_for,
)

#: Perturbed models kept per process (grid sweeps reuse a few; random ones rarely repeat).
MODEL_CACHE = 64


@dataclass
class Context:
    """What every member of one sweep shares, built once per process."""

    spec: SweepSpec
    robot: Robot
    trajectory: Trajectory
    joints: list[str]
    links: list[str]
    _models: OrderedDict[tuple[object, ...], Robot] = field(default_factory=OrderedDict)
    _feedforward: dict[tuple[object, ...], np.ndarray] = field(default_factory=dict)
    _substeps: dict[float, int] = field(default_factory=dict)

    def substeps(self, rate: float) -> int:
        """RK4 steps per control period at ``rate`` [Hz]: none longer than MAX_SUBSTEP, and as
        many as the nominal arm's viscous friction needs (:func:`default_substeps`, an
        experiment's default), so a sweep integrates the plant as ``track`` does; or [setup]
        substeps where the file gives it."""
        if self.spec.setup.substeps is not None:
            return self.spec.setup.substeps
        hit = self._substeps.get(rate)
        if hit is None:
            try:
                friction = default_substeps(self.robot, self.trajectory, self.spec.setup.duration,
                                            rate=rate)
            except ModelError as exc:
                raise ConfigError(f"{self.spec.path}: rate = {rate:g} Hz: {exc}") from None
            hit = self._substeps[rate] = max(substeps_for(rate), friction)
        return hit

    def check_plant(self, q0: np.ndarray, rate: float, where: str) -> None:
        """ConfigError when the nominal plant's dry friction cannot be integrated from ``q0``
        [rad or m] at ``rate`` [Hz] (:func:`~boundtrack.sim.plant.check_dry_friction`): said
        before the sweep's folder is made, not by its first batch."""
        if self.spec.setup.mode != "sampled":
            return
        try:
            check_dry_friction(self.robot, q0, 1.0 / rate, self.substeps(rate),
                               substeps_key="the sweep file's [setup] substeps",
                               robot_table="[setup.robot]")
        except InputError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    def perturbed(
        self, mass: np.ndarray, inertia: np.ndarray, friction: np.ndarray, payload: float
    ) -> Robot:
        """The nominal arm with these errors and payload (cached)."""
        if payload == 0.0 and not (mass.any() or inertia.any() or friction.any()):
            return self.robot
        key = (tuple(mass.tolist()), tuple(inertia.tolist()), tuple(friction.tolist()), payload)
        hit = self._models.get(key)
        if hit is not None:
            self._models.move_to_end(key)
            return hit
        setup = self.spec.setup
        robot = perturbed_robot(
            self.robot, mass, inertia, friction, payload, setup.payload_frame, setup.payload_radius
        )
        self._models[key] = robot
        if len(self._models) > MODEL_CACHE:
            self._models.popitem(last=False)
        return robot

    def models(self, m: Member) -> tuple[Robot, Robot]:
        """(plant, believed) for member ``m`` (see :mod:`boundtrack.sweep.perturb`)."""
        if self.spec.setup.model_error == "controller":
            zero_l, zero_j = np.zeros(len(self.links)), np.zeros(len(self.joints))
            plant = self.perturbed(zero_l, zero_l, zero_j, m.payload)
            return plant, self.perturbed(m.mass_error, m.inertia_error, m.friction_error, 0.0)
        plant = self.perturbed(m.mass_error, m.inertia_error, m.friction_error, m.payload)
        return plant, self.robot

    def controller(self, m: Member, believed: Robot) -> TrackingController:
        gains = Gains.for_robot(believed, **{g: m.gains[g] for g in GAINS})
        return make_controller(m.controller, believed, gains)


_CONTEXTS: dict[str, Context] = {}


def check_same_inputs(started: Inputs, now: Inputs) -> None:
    """Refuse to compute rows from other inputs than those the sweep started with."""
    if fingerprint_of(started) == fingerprint_of(now):
        return
    diff = "; ".join(f"{s} ({d})" for s, d in changes(started, now)) or "its inputs"
    raise ConfigError(
        f"{diff}: not what the sweep started with; a file was edited while the sweep ran, or "
        "(on a cluster) a worker sees other files or package versions. The finished batches "
        "are saved; run the sweep again (it says what to do if they no longer match)"
    )


def context(spec: SweepSpec) -> Context:
    """The process's context for ``spec`` (built on first use)."""
    fp = spec.fingerprint()
    ctx = _CONTEXTS.get(fp)
    if ctx is None:
        setup = spec.setup
        robot = load_robot(setup.robot, **setup.robot_options)
        try:  # the joint count, and q_d inside the position and velocity limits
            trajectory = make_trajectory_table(setup.trajectory, robot, f"{spec.path} [setup]")
            check_limits(robot, trajectory, setup.duration)
        except TrajectoryError as exc:
            paper = setup.trajectory.get("type") == "paper" and robot.nv != 2
            raise ConfigError(
                f"{spec.path} [setup] trajectory: {exc}" + (
                    f"; the paper's trajectory (the default when [setup] names none) is for "
                    f"its 2-DOF arm: give {robot.name}'s own, e.g. trajectory = {{ type = "
                    f"\"ramped_sinusoid\", offset = [...], amplitude = 0.1, omega = 1.0 }} "
                    f"with {robot.nv} offsets [rad or m] (boundtrack track --robot ... "
                    "--write-config FILE writes a default one to copy)" if paper else "")
            ) from None
        ctx = Context(spec, robot, trajectory, list(robot.joint_names), moving_links(robot))
        _CONTEXTS.clear()  # one sweep per process at a time
        _CONTEXTS[fp] = ctx
    return ctx


def member_factory(spec: SweepSpec) -> MemberFactory:
    """The :class:`MemberFactory` of ``spec`` for its robot."""
    ctx = context(spec)
    qd0 = ctx.trajectory.evaluate(0.0)[0]
    robot = ctx.robot
    if spec.setup.payload_frame is not None:  # a misspelt frame: before the folder is made
        try:
            tool_frame(robot, spec.setup.payload_frame)
        except ConfigError as exc:
            raise ConfigError(f"{spec.path} {exc}") from None
    return MemberFactory(spec, ctx.joints, ctx.links, qd0,
                         limits=(robot.lower, robot.upper, robot.position_units),
                         check_plant=ctx.check_plant)


# -- simulation ----------------------------------------------------------------------------------


def simulate_member(spec: SweepSpec, m: Member) -> Run:
    """Simulate member ``m`` alone (the reference path); raises SimulationError on divergence."""
    ctx = context(spec)
    plant, believed = ctx.models(m)
    ctrl = ctx.controller(m, believed)
    setup = spec.setup
    meta = {"sweep": spec.name, "member": m.index}
    if setup.mode == "continuous":
        return simulate(
            ctrl,
            ctx.trajectory,
            setup.duration,
            q0=m.q0,
            v0=np.zeros(plant.nv),
            filter_init=setup.filter_init,
            clip=setup.clip,
            metadata=meta,
        )
    # the plant integrated, the believed model in the controller, q read through the encoder;
    # the run's e is the true error q_d - q
    encoder = Encoder(m.encoder_counts, m.noise, m.noise_seed, angles=plant.revolute)
    meta["encoder"] = None if encoder.exact else {"step": encoder.step, "noise": encoder.noise}
    return simulate_sampled(
        ctrl,
        ctx.trajectory,
        setup.duration,
        rate=m.rate,
        substeps=ctx.substeps(m.rate),
        q0=m.q0,
        filter_init=setup.filter_init,
        clip=setup.clip,
        plant=plant,
        measure=None if encoder.exact else encoder,
        metadata=meta,
    )


# -- rows ----------------------------------------------------------------------------------------


def member_inputs(ctx: Context, m: Member) -> dict[str, object]:
    """Every input of member ``m`` as flat columns (SI units, radians)."""
    row: dict[str, object] = {
        "member": m.index,
        "grid_index": m.grid_index,
        "sample": m.sample,
        "controller": m.controller,
    }
    for g in GAINS:
        for j, x in zip(ctx.joints, m.gains[g]):
            row[f"{g}.{j}"] = float(x)
    for name, vec, labels in (
        ("q0", m.q0, ctx.joints),
        ("e0", m.e0, ctx.joints),
        ("mass_error", m.mass_error, ctx.links),
        ("inertia_error", m.inertia_error, ctx.links),
        ("friction_error", m.friction_error, ctx.joints),
    ):
        for label, x in zip(labels, vec):
            row[f"{name}.{label}"] = float(x)
    row.update(payload=m.payload, encoder_counts=m.encoder_counts, noise=m.noise, rate=m.rate)
    for axis, value in m.axes.items():
        if axis in row or isinstance(value, np.ndarray):
            continue  # per-joint / per-link draws are in the columns above
        row[axis] = value if isinstance(value, str | int | float) else str(value)
    return row


def joint_bands(robot: Robot, band: float) -> np.ndarray:
    """Per joint, the adjusting-time band: ``band`` ([setup] band) [rad] on revolute joints,
    :data:`~boundtrack.analysis.metrics.PRISMATIC_BAND` (0.1 mm) [m] on prismatic ones."""
    return np.where(robot.revolute, band, PRISMATIC_BAND)


def score(
    ctx: Context,
    m: Member,
    run: Run | None,
    message: str = "",
    controller: TrackingController | None = None,
) -> dict[str, object]:
    """The scores of member ``m`` from its run (``None`` or partial when it failed);
    ``controller`` is the member's, when the caller has built it already."""
    joints, lim = ctx.joints, ctx.robot.effort_limit
    nan = float("nan")
    out: dict[str, object] = {"ok": not message, "message": message}
    bands = joint_bands(ctx.robot, ctx.spec.setup.band)
    metrics = evaluate_metrics(run, bands) if run is not None and not message else None
    for key, attr in (
        ("rms", "rms"),
        ("adjust", "adjusting_time"),
        ("overshoot", "overshoot"),
        ("final_e", "final_error"),
    ):
        vals = getattr(metrics, attr) if metrics is not None else [nan] * len(joints)
        for j, x in zip(joints, vals):
            out[f"{key}.{j}"] = float(x)
    out["rms_norm"] = float(metrics.rms_norm) if metrics is not None else nan
    has_tau = run is not None and run.tau.shape[0] > 0
    peak = np.max(np.abs(run.tau), axis=0) if has_tau else np.full(len(joints), nan)
    for j, x in zip(joints, peak):
        out[f"peak_tau.{j}"] = float(x)
    out["peak_ratio"] = float(np.max(peak / lim)) if has_tau else nan
    if has_tau:
        at_limit = np.abs(run.tau) >= lim  # type: ignore[union-attr]
        out["limit_hit"] = bool(at_limit.any())
        out["limit_joints"] = int(at_limit.any(axis=0).sum())
        dt = float(run.t[1] - run.t[0]) if run.t.size > 1 else 0.0  # type: ignore[union-attr]
        out["limit_time"] = float(at_limit.any(axis=1).sum() * dt)
    else:
        out["limit_hit"], out["limit_joints"], out["limit_time"] = False, 0, nan
    certified, bound = certificate(ctx, m, controller)
    out["certified"] = bool(certified)
    for j, x in zip(joints, bound):
        out[f"bound.{j}"] = float(x)
    return out


def certificate(
    ctx: Context, m: Member, controller: TrackingController | None = None
) -> tuple[bool, np.ndarray]:
    """(certified, per-joint bound B [N.m]) of Eq. (16) for member ``m`` (see .certificate);
    ``controller`` is the member's (:meth:`Context.controller`), built here when not given."""
    believed_key: tuple[object, ...] = ()
    if ctx.spec.setup.model_error == "controller":
        believed_key = tuple(
            tuple(v.tolist()) for v in (m.mass_error, m.inertia_error, m.friction_error)
        )
    ff = ctx._feedforward.get(believed_key)
    _, believed = ctx.models(m)
    if ff is None:
        ff = feedforward_part(believed, ctx.trajectory, ctx.spec.setup.duration)
        ctx._feedforward[believed_key] = ff
    if controller is None:
        controller = ctx.controller(m, believed)
    return member_bound(ff, controller, believed.effort_limit)


def evaluate_member(spec: SweepSpec, m: Member) -> dict[str, object]:
    """The row of member ``m``: its inputs and scores, by the per-member reference path."""
    ctx = context(spec)
    try:
        run: Run | None = simulate_member(spec, m)
        message = ""
    except SimulationError as exc:
        run = exc.run if isinstance(exc.run, Run) else None
        message = str(exc) or "simulation failed"
    row = member_inputs(ctx, m)
    row.update(score(ctx, m, run, message))
    return row


def batchable(spec: SweepSpec, m: Member) -> bool:
    """Whether :func:`boundtrack.sim.batch.simulate_batch` can run member ``m``: every
    sampled-data member can (its encoder reads the same values in a batch as alone)."""
    return spec.setup.mode == "sampled"


def _evaluate_batched(ctx: Context, members: Sequence[Member]) -> list[dict[str, object]]:
    """Rows of members sharing a control rate, simulated in lockstep (each with its own
    controller: saturation, gains and believed model)."""
    setup = ctx.spec.setup
    batch, controllers = [], []
    for m in members:
        plant, believed = ctx.models(m)
        ctrl = ctx.controller(m, believed)
        controllers.append(ctrl)
        encoder = Encoder(m.encoder_counts, m.noise, m.noise_seed, angles=plant.revolute)
        batch.append(BatchMember(controller=ctrl, q0=m.q0, plant=plant,
                                 measure=None if encoder.exact else encoder))
    rate = members[0].rate
    result = simulate_batch(
        controllers[0],
        ctx.trajectory,
        setup.duration,
        batch,
        rate=rate,
        substeps=ctx.substeps(rate),
        filter_init=setup.filter_init,
        clip=setup.clip,
        num_threads=1,  # parallelism comes from the worker processes
        metadata={"sweep": ctx.spec.name},
    )
    rows = []
    for i, m in enumerate(members):
        row = member_inputs(ctx, m)
        row.update(score(ctx, m, result.run(i), result.messages[i], controllers[i]))
        rows.append(row)
    return rows


def evaluate_batch(
    spec: SweepSpec, members: Sequence[Member], inputs: Inputs | None = None
) -> list[dict[str, object]]:
    """Rows of a batch of members (one worker task), in the members' order.

    Members that :func:`batchable` admits are grouped by control rate and each group (every
    controller, saturation and encoder member together) is simulated in lockstep by
    :func:`boundtrack.sim.batch.simulate_batch`, which computes for every member exactly what
    its single run computes; the others (continuous time) and lone members take the
    per-member path, :func:`evaluate_member`.

    ``inputs`` are the sweep's inputs when it started (:meth:`SweepSpec.inputs`); if this
    process reads other ones (a file edited meanwhile, a cluster worker with other files or
    package versions), a :class:`ConfigError` names them and no row is computed.
    """
    if inputs is not None:
        check_same_inputs(inputs, spec.inputs())
    ctx = context(spec)
    rows: dict[int, dict[str, object]] = {}
    groups: dict[float, list[Member]] = {}
    for m in members:
        if batchable(spec, m):
            groups.setdefault(m.rate, []).append(m)
        else:
            rows[m.index] = evaluate_member(spec, m)
    for group in groups.values():
        if len(group) == 1:
            rows[group[0].index] = evaluate_member(spec, group[0])
        else:
            rows.update((m.index, r) for m, r in zip(group, _evaluate_batched(ctx, group)))
    return [rows[m.index] for m in members]
