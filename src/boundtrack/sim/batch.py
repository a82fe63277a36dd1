"""Batched sampled-data simulation: B closed loops advanced in lockstep.

Gain studies, robustness studies and certification run the same sampled-data loop many times.
:func:`simulate_batch` advances B of them together: members may differ in gains, initial state,
filter initial state, the plant (a :class:`~boundtrack.model.robot.Robot` with perturbed inertias or
friction) and the model the controller believes (its feedforward and friction). Every tick
evaluates the shared reference once, forms the saturated feedback and the exact filter update on
(B, n) arrays, computes all feedforwards with one ``pinocchio.rneaInParallel`` call and each RK4
stage of all plants with one ``pinocchio.abaInParallel`` call (per group of members sharing a
model, see below).

Each member computes exactly what :func:`boundtrack.sim.sampled.simulate_sampled` computes for it
alone: the same table of q_d, q̇d, q̈d, the same element-wise operations in the same order (steps
1-6 of :mod:`boundtrack.sim.sampled`), the same classical RK4 with the torque held, and Pinocchio's
ABA in the same (WORLD) convention. For arms without continuous joints the runs agree to the last
bit with the single run's numpy tick; with its optional compiled tick
(:mod:`boundtrack.sim.kernels`)
they agree to the rounding of arctan/tanh, and with continuous joints to the rounding of the angle
wrap (``tests/test_batch.py`` checks equality and 1e-9).

Models. Pinocchio's batched calls take one model for the whole batch (a ``ModelPool`` holds one
copy per thread), so members are grouped by model: members whose plant (or believed model) is the
same :class:`Robot` object share one call; a batch of B distinct perturbed plants therefore
makes B small calls per RK4 stage and is no faster than B single runs on that part. Friction and
effort limits are per member and vectorized whatever the grouping. Perturb friction by giving
each member a Robot copy with its own ``friction`` but the same ``model`` object (see
:func:`with_friction`) and the members still share one batched call.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .._checks import check_duration, check_rate, check_substeps, initial_vector
from .._version import __version__
from ..control.law import Gains, TrackingController, check_controller
from ..control.trajectories import Trajectory, check_dof
from ..errors import InputError, SimulationError
from ..model.robot import Robot, as_joint_vector
from .budget import check_max_velocity, check_samples, diverged
from .groups import MIN_MEMBERS_PER_THREAD  # noqa: F401 (documented here for batch users)
from .measure import Readings
from .plant import Plant, check_dry_friction
from .run import Run, filter_init_metadata, setting_metadata, user_metadata
from .tick import Law, Tick

#: Largest recorded history (q, v, e, xi, tau of every member at every tick) [bytes].
MAX_RECORD_BYTES = 4 * 2**30

@dataclass(frozen=True)
class BatchMember:
    """One closed loop of a batch: what differs from the batch's base setting.

    ``None`` keeps the base: the base controller's gains, q(0) = q̇(0) = 0, the batch's
    ``filter_init``, and the controller's robot as both plant and believed model.
    """

    gains: Gains | None = None
    q0: object = None
    v0: object = None
    filter_init: str | np.ndarray | None = None
    plant: Robot | None = None
    model: Robot | None = None
    #: What the controller reads of q: None (exact), an :class:`~boundtrack.sim.measure.Encoder`
    #: or a callable q -> reading [rad]; one per member (its noise generator is its own).
    measure: Callable[[np.ndarray], np.ndarray] | None = None
    #: The member's own controller (its law, saturation, gains and believed model), instead of
    #: the batch's with ``gains`` / ``model``; members of other saturations batch together.
    controller: TrackingController | None = None


def with_friction(robot: Robot, friction: object) -> Robot:
    """A copy of ``robot`` with viscous friction F_v = ``friction`` [N.m.s/rad] that shares its
    Pinocchio model (so batch members differing only in friction share one batched call).

    ``friction`` is one value for all joints, one per joint, or ``{joint: value}``, as
    :func:`~boundtrack.model.load.load_urdf` takes it (checked the same way, naming the joint).
    """
    fv = as_joint_vector(
        friction, robot.joint_names, "viscous friction F_v", "N.m.s/rad", positive=False
    )
    copy = replace(robot, friction=fv)
    copy.data = robot.data
    return copy


@dataclass
class BatchRun:
    """The result of :func:`simulate_batch`.

    Shapes: ``t`` (N+1,) the ticks t_k = k / rate [s]; ``q_des``, ``qd_des`` (N+1, n), shared;
    with ``record``: ``q``, ``v``, ``e``, ``xi``, ``tau`` (B, N+1, n) per member and tick (entries
    after a member stopped are NaN), else None. Always: ``q_final``, ``v_final`` (B, n) at the
    member's last good tick; ``rms`` (B, n) [rad], Eq. (41) by the trapezoidal rule over the
    member's ticks (what :func:`boundtrack.analysis.metrics.rms` gives on its run); ``peak_torque``
    (B, n) max_k |tau_k| [N.m]; ``samples`` (B,) ticks recorded per member; ``success`` (B,)
    and ``messages`` (why a member stopped, "" otherwise).
    """

    t: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    q_final: np.ndarray
    v_final: np.ndarray
    rms: np.ndarray
    peak_torque: np.ndarray
    samples: np.ndarray
    success: np.ndarray
    messages: list[str]
    metadata: dict[str, object]
    member_metadata: list[dict[str, object]] = field(default_factory=list)
    q: np.ndarray | None = None
    v: np.ndarray | None = None
    e: np.ndarray | None = None
    xi: np.ndarray | None = None
    tau: np.ndarray | None = None

    def __repr__(self) -> str:
        """One line: robot, controller, members and how many stopped, duration, rate, the worst
        RMS error (not every array)."""
        meta = self.metadata
        ctrl = meta.get("controller")
        name = ctrl.get("name", "?") if isinstance(ctrl, dict) else "?"
        units = meta.get("joint_units") or ["rad"] * self.rms.shape[-1]
        stopped = int(np.count_nonzero(~self.success))
        worst = "n/a"
        if self.rms.size and np.isfinite(self.rms).any():
            i, j = np.unravel_index(int(np.nanargmax(self.rms)), self.rms.shape)
            names = meta.get("joint_names") or [str(k) for k in range(self.rms.shape[-1])]
            worst = f"{float(self.rms[i, j]):.3g} {units[j]} (member {i}, {names[j]})"
        return (f"BatchRun(robot={meta.get('robot', '?')!r}, controller={name!r}, "
                f"{self.size} members{f' ({stopped} stopped)' if stopped else ''}, "
                f"{float(self.t[-1] - self.t[0]):g} s at {meta.get('rate', float('nan')):g} Hz, "
                f"{'recorded' if self.q is not None else 'summaries only'}, "
                f"worst RMS e = {worst})")

    @property
    def size(self) -> int:
        """B, the number of members."""
        return int(self.success.size)

    @property
    def member_steps(self) -> int:
        """Member-periods simulated: the sum over members of their completed control periods."""
        return int(np.sum(self.samples - 1))

    def run(self, i: int) -> Run:
        """Member ``i`` as a :class:`Run` (needs ``record=True``), as ``simulate_sampled``
        returns it alone (truncated to its good ticks when it stopped early)."""
        if self.q is None:
            raise InputError("this batch was simulated with record=False; rerun with record=True")
        if not -self.size <= i < self.size:
            raise InputError(f"member {i} does not exist; the batch has {self.size} members")
        m = int(self.samples[i])
        arrays = {k: getattr(self, k)[i, :m] for k in ("q", "v", "e", "xi", "tau")}
        meta = dict(self.metadata)
        meta.update(self.member_metadata[i])
        return Run(
            t=self.t[:m],
            q_des=self.q_des[:m],
            qd_des=self.qd_des[:m],
            metadata=meta,
            success=bool(self.success[i]),
            message=self.messages[i],
            **arrays,
        )


@dataclass
class _Setting:
    """The members sorted so that those sharing a Pinocchio model are contiguous."""

    order: list[int]
    members: list[BatchMember]
    controllers: list[TrackingController]
    plants: list[Robot]


def _check_robot(robot: Robot, base: Robot, what: str, i: int) -> None:
    if robot.joint_names != base.joint_names or not np.array_equal(
        robot.continuous, base.continuous
    ):
        raise InputError(
            f"batch member {i}: the {what} has joints {robot.joint_names}, the controller's "
            f"robot {base.joint_names}; every plant and model of a batch needs the same joints"
        )


def _sorted_setting(controller: TrackingController, members: list[BatchMember]) -> _Setting:
    """Each member's controller (the base one with its gains and believed model) and plant,
    sorted by (plant model, believed model) so that shared models make one batched call."""
    base = controller.robot
    plants, ctrls = [], []
    for i, m in enumerate(members):
        if not isinstance(m, BatchMember):
            raise InputError(f"batch member {i} is a {type(m).__name__}, not a BatchMember")
        plant = m.plant if m.plant is not None else base
        _check_robot(plant, base, "plant", i)
        plants.append(plant)
        if m.controller is not None:
            if m.gains is not None or m.model is not None:
                raise InputError(f"batch member {i}: give its own controller, or gains and "
                                 "model for the batch's controller, not both")
            _check_robot(m.controller.robot, base, "controller's robot", i)
            ctrls.append(m.controller)
            continue
        model = m.model if m.model is not None else base
        _check_robot(model, base, "believed model", i)
        g = m.gains if m.gains is not None else controller.gains
        if g.joint_names and g.joint_names != base.joint_names:
            raise InputError(f"batch member {i}: gains are for joints {g.joint_names}")
        same = m.gains is None and m.model is None
        ctrls.append(controller if same else controller.replaced(robot=model, gains=g))
    first_seen: dict[int, int] = {}
    for r in plants + [c.robot for c in ctrls]:
        first_seen.setdefault(id(r.model), len(first_seen))
    order = sorted(range(len(members)), key=lambda i: (
        first_seen[id(plants[i].model)], first_seen[id(ctrls[i].robot.model)], i))
    return _Setting(order, [members[i] for i in order], [ctrls[i] for i in order],
                    [plants[i] for i in order])


class _Summaries:
    """What a batch keeps per member without its history: RMS error, peak torque, samples."""

    def __init__(self, B: int, n: int, n_hist: int, record: bool) -> None:
        self.hist = ({k: np.full((B, n_hist, n), np.nan) for k in ("q", "v", "e", "xi", "tau")}
                     if record else None)
        self.e2_sum, self.e2_first, self.e2_last, self.peak = (np.zeros((B, n)) for _ in range(4))
        self.samples = np.zeros(B, dtype=int)
        self.alive = np.ones(B, dtype=bool)
        self.any_dead = False

    def add(self, k: int, q: np.ndarray, v: np.ndarray, e: np.ndarray, xi: np.ndarray,
            tau: np.ndarray) -> None:
        alive = self.alive
        if self.hist is not None:
            rows = alive if self.any_dead else slice(None)
            for key, val in (("q", q), ("v", v), ("e", e), ("xi", xi), ("tau", tau)):
                self.hist[key][rows, k] = val[rows]
        e2 = e * e
        if self.any_dead:
            self.e2_sum[alive] += e2[alive]
            self.e2_last[alive] = e2[alive]
            np.maximum(self.peak, np.where(alive[:, None], np.abs(tau), 0.0), out=self.peak)
            self.samples[alive] += 1
        else:
            self.e2_sum += e2
            self.e2_last[:] = e2
            np.maximum(self.peak, np.abs(tau), out=self.peak)
            self.samples += 1
        if k == 0:
            self.e2_first[:] = e2

    def stop(self, members: np.ndarray | None) -> None:
        """Members (a mask, or None for none) that stop running here."""
        if members is not None and members.any():
            self.alive &= ~members
            self.any_dead = True

    def rms(self, h: float) -> np.ndarray:
        """Eq. (41) [rad] by the trapezoidal rule over each member's ticks."""
        T = (self.samples - 1) * h
        with np.errstate(invalid="ignore", divide="ignore"):
            integral = h * (self.e2_sum - 0.5 * (self.e2_first + self.e2_last))
            return np.sqrt(integral / T[:, None])


def _stopped(q: np.ndarray, v: np.ndarray, alive: np.ndarray, max_velocity: float,
             t_next: float, messages: list[str], robot: Robot) -> np.ndarray | None:
    """Members that diverged in the last period (messages filled in, naming the fastest of
    ``robot``'s joints), or None."""
    if np.isfinite(q).all() and np.isfinite(v).all() and np.abs(v).max() <= max_velocity:
        return None  # whole-batch checks first (cheap); per member only when something is wrong
    bad = ~(np.isfinite(q).all(axis=1) & np.isfinite(v).all(axis=1))
    fast = np.abs(v).max(axis=1) > max_velocity
    stop = (bad | fast) & alive
    for i in np.flatnonzero(stop):
        messages[i] = (
            f"the state became non-finite at t = {t_next:.6g} s" if bad[i] else
            diverged(t_next, v[i], max_velocity, robot)
        )
    return stop


def _check_arguments(controller: object, members: Sequence[BatchMember] | int,
                     duration: float, rate: float, substeps: int, num_threads: int | None
                     ) -> tuple[list[BatchMember], int, int]:
    check_controller(controller, "simulate_batch")
    if isinstance(members, int):
        if members < 1:
            raise InputError(f"a batch needs at least one member, got {members}")
        members = [BatchMember()] * members
    members = list(members)
    if not members:
        raise InputError("a batch needs at least one member, got an empty list")
    check_duration(duration)
    check_rate(rate)
    substeps = check_substeps(substeps)
    nt = 1 if num_threads is None else int(num_threads)
    if nt < 1:
        raise InputError(f"num_threads must be >= 1, got {num_threads!r}")
    return members, substeps, nt


def simulate_batch(
    controller: TrackingController,
    trajectory: Trajectory,
    duration: float,
    members: Sequence[BatchMember] | int,
    *,
    rate: float = 1000.0,
    substeps: int = 1,
    filter_init: str | np.ndarray = "zero",
    clip: bool = False,
    max_velocity: float = 1e3,
    record: bool = True,
    num_threads: int | None = None,
    progress: Callable[[float], None] | None = None,
    metadata: dict[str, object] | None = None,
) -> BatchRun:
    """Simulate B sampled-data closed loops in lockstep (see the module docstring).

    ``controller`` gives the law (its class, so a subclass's own law runs for every member) and
    saturation and, for members without their own, the gains and robot. ``members`` is a list
    of :class:`BatchMember` (or B, for B copies of the base setting). ``rate`` [Hz],
    ``substeps``, ``clip``, ``max_velocity`` [rad/s] are those of
    :func:`~boundtrack.sim.sampled.simulate_sampled`; ``duration`` [s] is rounded to whole
    periods. A member that diverges stops there (``success`` False, its message says when and
    why) while the others go on; a user's law that fails after the first tick (a NaN torque,
    or an exception it raises) stops every running member there, the same way. ``record``
    keeps every member's history (needed by :meth:`BatchRun.run`); without it only the
    summaries are kept. ``num_threads`` for Pinocchio's parallel calls (default 1; a group of
    members sharing a model uses at most one thread per
    :data:`~boundtrack.sim.groups.MIN_MEMBERS_PER_THREAD` members). More threads pay only on
    cores nobody else uses: Pinocchio's OpenMP threads wait for each other at every call, so
    one descheduled thread stalls the batch.
    """
    members, substeps, nt = _check_arguments(controller, members, duration, rate, substeps,
                                             num_threads)
    metadata = user_metadata(metadata)
    base = controller.robot
    n, B, rate = base.nv, len(members), float(rate)
    max_velocity = _check_run(trajectory, base, duration, rate, max_velocity)
    n_hist = max(1, int(round(duration * rate))) + 1  # the ticks 0 .. N, N periods
    _check_record(B, n_hist, n, record)
    s = _sorted_setting(controller, members)
    modes = [m.filter_init if m.filter_init is not None else filter_init for m in s.members]
    tick = Tick(Law(s.controllers, clip=clip, num_threads=nt), trajectory, rate,
                filter_init=modes if B > 1 else modes[0], horizon=duration)
    plant = Plant(s.plants, tick.period, substeps, num_threads=nt)
    read = Readings([m.measure for m in s.members], base.joint_names, s.order)
    q, v = _initial(s.members, base, B)
    _check_dry_friction(s, q, tick.period, substeps)
    q_init, v_init = q.copy(), v.copy()
    t_out = np.arange(n_hist) / rate
    q_des, qd_des = np.empty((n_hist, n)), np.empty((n_hist, n))
    out = _Summaries(B, n, n_hist, record)
    messages = [""] * B
    q_keep, v_keep = q.copy(), v.copy()
    one = B == 1
    for k in range(n_hist):
        try:
            tau = tick.compute(float(t_out[k]), read(q)[0] if one else read(q))
        except SimulationError as exc:  # a user's law: a NaN torque, or an error it raised
            if k == 0:
                raise
            _law_failed(out, messages, q, v, q_keep, v_keep, f"{exc} at t = {t_out[k]:.6g} s")
            break
        q_des[k], qd_des[k] = tick.q_des, tick.qd_des
        e = tick.e if read.exact else base.difference(q, tick.q_des)  # the true error
        out.add(k, q, v, e.reshape(B, n), tick.xi.reshape(B, n), tau.reshape(B, n))
        if k == n_hist - 1:
            break
        q, v = _step(plant, q, v, tau, one)
        out.stop(_stopped(q, v, out.alive, max_velocity, t_out[k + 1], messages, base))
        if out.any_dead and not _hold_stopped(out.alive, q, v, q_keep, v_keep):
            break
        if progress is not None and k % 1000 == 0:
            progress(float(t_out[k]))
    final_q, final_v = (np.where(out.alive[:, None], x, keep) for x, keep in ((q, q_keep),
                                                                            (v, v_keep)))
    return _result(s, controller, trajectory, tick, plant, out, messages, t_out, q_des, qd_des,
                   final_q, final_v, q_init, v_init, filter_init, clip, metadata)


def _check_run(trajectory: Trajectory, base: Robot, duration: float, rate: float,
               max_velocity: float) -> float:
    """The trajectory's joints, the samples the shared reference and summaries hold, and
    ``max_velocity`` [rad/s] (returned as a float), checked."""
    check_dof(trajectory, base)
    check_samples(duration, rate, base.nv)
    return check_max_velocity(max_velocity)


def _check_dry_friction(s: _Setting, q: np.ndarray, period: float, substeps: int) -> None:
    """:func:`~boundtrack.sim.plant.check_dry_friction` for every member's plant at its q(0)
    (once per distinct plant and q(0)), naming the member it refuses."""
    seen: set[tuple[int, bytes]] = set()
    for j, (plant, qj) in enumerate(zip(s.plants, q)):
        key = (id(plant), qj.tobytes())
        if plant.has_coulomb and key not in seen:
            seen.add(key)
            check_dry_friction(plant, qj, period, substeps, who=f"batch member {s.order[j]}: ")


def _step(plant: Plant, q: np.ndarray, v: np.ndarray, tau: np.ndarray, one: bool
          ) -> tuple[np.ndarray, np.ndarray]:
    """The plant over one period from (q, v) (B, n) with tau held (one member: its own call)."""
    if one:
        q1, v1 = plant.step(q[0], v[0], tau)
        return q1[None], v1[None]
    return plant.step(q, v, tau)


def _law_failed(out: _Summaries, messages: list[str], q: np.ndarray, v: np.ndarray,
                q_keep: np.ndarray, v_keep: np.ndarray, why: str) -> None:
    """Stop every running member where a user's law failed (it is called for the whole batch
    at once): each keeps its samples up to the last tick and its state at the failing one."""
    alive = out.alive
    q_keep[alive], v_keep[alive] = q[alive], v[alive]
    if alive.size > 1:
        why += " (the law is evaluated for every member at once: all stop there)"
    for i in np.flatnonzero(alive):
        messages[i] = why
    alive[:] = False
    out.any_dead = True


def _check_record(B: int, n_hist: int, n: int, record: bool) -> None:
    """Refuse a recording larger than :data:`MAX_RECORD_BYTES` (five (B, ticks, n) arrays)."""
    if record and 5 * B * n_hist * n * 8 > MAX_RECORD_BYTES:
        raise InputError(
            f"recording {B} members x {n_hist} ticks x {n} joints needs "
            f"{5 * B * n_hist * n * 8 / 2**30:.1f} GiB; pass record=False to keep only the "
            "summaries (final state, RMS, peak torque), or split the batch"
        )


def _hold_stopped(alive: np.ndarray, q: np.ndarray, v: np.ndarray, q_keep: np.ndarray,
                  v_keep: np.ndarray) -> bool:
    """Stopped members stay at their last good state (in place); the others' states are kept
    as their last good ones. False when no member is left running."""
    q[~alive], v[~alive] = q_keep[~alive], v_keep[~alive]
    q_keep[alive], v_keep[alive] = q[alive], v[alive]
    return bool(alive.any())


def _initial(members: list[BatchMember], base: Robot, B: int) -> tuple[np.ndarray, np.ndarray]:
    """The members' q(0) and q̇(0) as (B, n) arrays, each checked per joint."""
    out = []
    for key, units in (("q0", base.position_units), ("v0", base.velocity_units)):
        values = [initial_vector(getattr(m, key), base.joint_names, key, units) for m in members]
        out.append(np.ascontiguousarray(np.array(values, dtype=float).reshape(B, base.nv)))
    return out[0], out[1]


def _result(s: _Setting, controller: TrackingController, trajectory: Trajectory, tick: Tick,
            plant: Plant, out: _Summaries, messages: list[str], t_out: np.ndarray,
            q_des: np.ndarray, qd_des: np.ndarray, final_q: np.ndarray, final_v: np.ndarray,
            q_init: np.ndarray, v_init: np.ndarray, filter_init: object, clip: bool,
            metadata: dict[str, object] | None) -> BatchRun:
    """The batch's results back in the caller's order, with its metadata."""
    B = len(s.order)
    inv = np.empty(B, dtype=int)
    inv[np.array(s.order)] = np.arange(B)
    # the setting a run alone records (its joints' units and locks among it); tau_M and F_v
    # are each member's
    meta: dict[str, object] = {
        key: value for key, value in setting_metadata(controller, trajectory).items()
        if key not in ("effort_limit", "friction")}
    meta |= {
        "duration": float(t_out[-1]),
        "clip": bool(clip),
        "mode": "sampled",
        "rate": tick.rate,
        "substeps": plant.substeps,
        "integrator": {"method": "RK4", "step": plant.dt, "substeps": plant.substeps},
        "batch": {"size": B, "num_threads": plant.num_threads,
                  "law": tick.law.kind + (" (compiled)" if tick.law.compiled else ""),
                  "plant_calls_per_stage": 1 if B == 1 else len(plant.groups.segments),
                  "feedforward_calls_per_tick": tick.law.feedforward_calls},
        "boundtrack_version": __version__,
    }
    meta.update(metadata)
    member_meta = []
    for j in inv:
        mm, ctrl = s.members[j], s.controllers[j]
        fi = mm.filter_init if mm.filter_init is not None else filter_init
        member_meta.append({
            "effort_limit": ctrl.robot.effort_limit.tolist(),
            "friction": ctrl.robot.friction.tolist(),
            "plant_friction": s.plants[j].friction.tolist(),
            "controller": ctrl.describe(),
            "q0": q_init[j].tolist(),
            "v0": v_init[j].tolist(),
            "filter_init": filter_init_metadata(fi),
        })
    result = BatchRun(
        t=t_out, q_des=q_des, qd_des=qd_des, q_final=final_q[inv], v_final=final_v[inv],
        rms=out.rms(tick.period)[inv], peak_torque=out.peak[inv], samples=out.samples[inv],
        success=out.alive[inv].copy(), messages=[messages[j] for j in inv], metadata=meta,
        member_metadata=member_meta,
    )
    if out.hist is not None:
        for key, val in out.hist.items():
            setattr(result, key, val[inv])
    return result
