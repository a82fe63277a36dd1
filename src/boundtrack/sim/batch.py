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
import pinocchio as pin

from .._checks import check_dof, check_duration, check_rate, check_substeps, initial_vector
from .._version import __version__
from ..control.filter import LinearFilter
from ..control.law import Gains, TrackingController
from ..control.trajectories import Trajectory
from ..errors import InputError
from ..model.robot import Robot, as_joint_vector
from .run import Run, filter_init_metadata
from .sampled import INPLACE_SATURATIONS

#: Largest recorded history (q, v, e, xi, tau of every member at every tick) [bytes].
MAX_RECORD_BYTES = 4 * 2**30

#: A group of members sharing a model is split over threads only from this many members per
#: thread: below it the threads' start-up and barrier cost more than they save (and on a busy
#: machine a descheduled thread stalls the whole call).
MIN_MEMBERS_PER_THREAD = 128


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


class _Groups:
    """Contiguous runs of members sharing one Pinocchio model, each with its ModelPool."""

    def __init__(self, robots: list[Robot], num_threads: int) -> None:
        self.segments: list[tuple[int, int, int, pin.ModelPool]] = []
        pools: dict[int, pin.ModelPool] = {}
        start = 0
        for i in range(1, len(robots) + 1):
            if i == len(robots) or robots[i].model is not robots[start].model:
                model = robots[start].model
                pool = pools.get(id(model))
                if pool is None:
                    pool = pools[id(model)] = pin.ModelPool(model, num_threads)
                threads = max(1, min(num_threads, (i - start) // MIN_MEMBERS_PER_THREAD))
                self.segments.append((start, i, threads, pool))
                start = i

    def rnea(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, out: np.ndarray) -> None:
        """out[i] = rnea(q[i], v[i], a[i]) for every member (arrays (B, nq) / (B, nv))."""
        for s, e, nt, pool in self.segments:
            pin.rneaInParallel(nt, pool, q[s:e].T, v[s:e].T, a[s:e].T, out[s:e].T)

    def aba(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, out: np.ndarray) -> None:
        """out[i] = aba(q[i], v[i], tau[i]) (Pinocchio's WORLD convention) for every member."""
        for s, e, nt, pool in self.segments:
            pin.abaInParallel(nt, pool, q[s:e].T, v[s:e].T, tau[s:e].T, out[s:e].T)


class _Chart:
    """Joint angles (B, n) -> Pinocchio configurations (B, nq), and errors q_d (-) q, batched."""

    def __init__(self, robot: Robot) -> None:
        # the chart Robot.configuration uses, built once in Robot.__post_init__
        self.identity = robot.identity_chart
        self.nq = robot.model.nq
        self.plain = np.flatnonzero(~robot.continuous)
        self.cont = np.flatnonzero(robot.continuous)
        self.iq_plain, self.iq_cos = robot.iq_other, robot.iq_continuous

    def configuration(self, theta: np.ndarray) -> np.ndarray:
        if self.identity:
            return theta
        out = np.empty((theta.shape[0], self.nq))
        out[:, self.iq_plain] = theta[:, self.plain]
        th = theta[:, self.cont]
        out[:, self.iq_cos] = np.cos(th)
        out[:, self.iq_cos + 1] = np.sin(th)
        return out

    def difference(self, theta: np.ndarray, theta_d: np.ndarray, out: np.ndarray) -> None:
        """out = theta_d (-) theta: plain subtraction, wrapped into (-pi, pi] on continuous
        joints (what Pinocchio's difference gives for them)."""
        np.subtract(theta_d, theta, out=out)
        if self.cont.size:
            d = out[:, self.cont]
            out[:, self.cont] = np.arctan2(np.sin(d), np.cos(d))


def _check_robot(robot: Robot, base: Robot, what: str, i: int) -> None:
    if robot.joint_names != base.joint_names or not np.array_equal(
        robot.continuous, base.continuous
    ):
        raise InputError(
            f"batch member {i}: the {what} has joints {robot.joint_names}, the controller's "
            f"robot {base.joint_names}; every plant and model of a batch needs the same joints"
        )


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

    ``controller`` gives the saturation and, for members without their own, the gains and robot.
    ``members`` is a list of :class:`BatchMember` (or B, for B copies of the base setting).
    ``rate`` [Hz], ``substeps``, ``clip``, ``max_velocity`` [rad/s] are those of
    :func:`~boundtrack.sim.sampled.simulate_sampled`; ``duration`` [s] is rounded to whole periods.
    A member that diverges stops there (``success`` False, its message says when and why) while
    the others go on. ``record`` keeps every member's history (needed by :meth:`BatchRun.run`);
    without it only the summaries are kept. ``num_threads`` for Pinocchio's parallel calls
    (default 1; a group of members sharing a model uses at most one thread per
    :data:`MIN_MEMBERS_PER_THREAD` members). More threads pay only on cores nobody else uses:
    Pinocchio's OpenMP threads wait for each other at every call, so one descheduled thread
    stalls the batch (on a shared 2-core machine 2 threads ran 2-7x slower than 1).
    """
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
    base = controller.robot
    n = base.nv
    check_dof(trajectory, base)
    B = len(members)
    rate = float(rate)
    h = 1.0 / rate
    n_ticks = max(1, int(round(duration * rate)))
    n_hist = n_ticks + 1
    if record and 5 * B * n_hist * n * 8 > MAX_RECORD_BYTES:
        raise InputError(
            f"recording {B} members x {n_hist} ticks x {n} joints needs "
            f"{5 * B * n_hist * n * 8 / 2**30:.1f} GiB; pass record=False to keep only the "
            "summaries (final state, RMS, peak torque), or split the batch"
        )

    # Members are simulated sorted by (plant, believed model) so that members sharing a
    # Pinocchio model are contiguous; results are put back in the caller's order at the end.
    plants, models, gains = [], [], []
    for i, m in enumerate(members):
        if not isinstance(m, BatchMember):
            raise InputError(f"batch member {i} is a {type(m).__name__}, not a BatchMember")
        plant = m.plant if m.plant is not None else base
        model = m.model if m.model is not None else base
        _check_robot(plant, base, "plant", i)
        _check_robot(model, base, "believed model", i)
        g = m.gains if m.gains is not None else controller.gains
        if g.joint_names and g.joint_names != base.joint_names:
            raise InputError(f"batch member {i}: gains are for joints {g.joint_names}")
        plants.append(plant)
        models.append(model)
        gains.append(g)
    first_seen: dict[int, int] = {}
    for r in plants + models:
        first_seen.setdefault(id(r.model), len(first_seen))
    order = sorted(range(B), key=lambda i: (first_seen[id(plants[i].model)],
                                            first_seen[id(models[i].model)], i))
    plants = [plants[i] for i in order]
    models = [models[i] for i in order]
    gains = [gains[i] for i in order]
    sorted_members = [members[i] for i in order]
    plant_groups = _Groups(plants, nt)
    model_groups = _Groups(models, nt)
    plant_chart, model_chart = _Chart(plants[0]), _Chart(models[0])  # same joints in all

    def stack(values: list[np.ndarray]) -> np.ndarray:
        return np.ascontiguousarray(np.array(values, dtype=float).reshape(B, -1))

    u = stack([g.u for g in gains])
    # a = exp(-U h), b = (1 - a) U per member with the single run's own (n,)-vector operations
    a_f = stack([np.exp(-g.u * h) for g in gains])
    b_f = stack([(1.0 - np.exp(-g.u * h)) * g.u for g in gains])
    ab = np.concatenate((a_f, b_f), axis=1)
    sig2 = np.concatenate((stack([g.ke for g in gains]), stack([g.kxi for g in gains])), axis=1)
    k2 = np.concatenate((stack([g.kp for g in gains]), stack([g.kd for g in gains])), axis=1)
    fv_ctrl = stack([r.friction for r in models])
    ctrl_friction = bool(np.any(fv_ctrl != 0.0))
    fv_plant = stack([r.friction for r in plants])
    lim = stack([r.effort_limit for r in models])
    neg_lim = -lim
    sat = controller.saturation
    inplace = INPLACE_SATURATIONS.get(sat.name)

    # the reference, tabulated exactly as SampledController.tabulate does for this horizon
    n_table = int(np.ceil(duration * rate - 1e-9)) + 1
    t_table = np.arange(n_table) / rate
    tq, tv, ta = (np.ascontiguousarray(x, dtype=float)
                  for x in trajectory.evaluate_many(t_table))
    if n_table < n_hist:  # the rounded horizon reaches past the table: evaluate the rest
        extra = [trajectory.evaluate(float(t)) for t in np.arange(n_table, n_hist) / rate]
        tq, tv, ta = (np.vstack([x] + [e[j] for e in extra]) for j, x in enumerate((tq, tv, ta)))
    t_out = np.arange(n_hist) / rate

    q = stack([initial_vector(m.q0, n, "q0", "rad") for m in sorted_members])
    v = stack([initial_vector(m.v0, n, "v0", "rad/s") for m in sorted_members])
    q_init, v_init = q.copy(), v.copy()

    w = np.zeros((B, 3 * n))  # [r | e | xi] per member, as in SampledController
    r_, e_, xi_ = w[:, :n], w[:, n : 2 * n], w[:, 2 * n :]
    z, re = w[:, n:], w[:, : 2 * n]
    s = np.empty((B, 2 * n))
    t2 = np.empty((B, 2 * n))
    fb = np.empty((B, n))
    tau = np.empty((B, n))
    vd_b = np.empty((B, n))
    ad_b = np.empty((B, n))

    hist = None
    if record:
        hist = {k: np.full((B, n_hist, n), np.nan) for k in ("q", "v", "e", "xi", "tau")}
    e2_sum = np.zeros((B, n))
    e2_first = np.zeros((B, n))
    e2_last = np.zeros((B, n))
    peak = np.zeros((B, n))
    samples = np.zeros(B, dtype=int)
    alive = np.ones(B, dtype=bool)
    messages = [""] * B
    any_dead = False
    q_keep, v_keep = q.copy(), v.copy()

    half, sixth = 0.5 * (h / substeps), (h / substeps) / 6.0
    dt = h / substeps

    def f(qs: np.ndarray, vs: np.ndarray) -> np.ndarray:
        out = np.empty((B, n))
        plant_groups.aba(plant_chart.configuration(qs), vs, tau - fv_plant * vs, out)
        return out

    for k in range(n_hist):
        # --- the controller's tick (steps 1-6 of boundtrack.sim.sampled) ---
        qd, vd, ad = tq[k], tv[k], ta[k]
        model_chart.difference(q, qd, e_)
        if k == 0:
            for i, m in enumerate(sorted_members):
                mode = m.filter_init if m.filter_init is not None else filter_init
                r_[i] = LinearFilter(gains[i].u).initial_state(e_[i].copy(), mode)
        np.multiply(u, e_, out=xi_)
        np.subtract(xi_, r_, out=xi_)
        vd_b[:] = vd
        ad_b[:] = ad
        model_groups.rnea(model_chart.configuration(q), vd_b, ad_b, tau)
        if ctrl_friction:
            np.add(tau, vd * fv_ctrl, out=tau)
        if inplace is not None:
            np.multiply(sig2, z, out=s)
            inplace(s, out=s)
        else:
            s[:] = sat.func(z, sig2)
        np.multiply(k2, s, out=s)
        np.add(s[:, :n], s[:, n:], out=fb)
        np.add(tau, fb, out=tau)
        if clip:
            np.maximum(tau, neg_lim, out=tau)
            np.minimum(tau, lim, out=tau)
        # --- record, summaries ---
        if hist is not None:
            rows = alive if any_dead else slice(None)
            for key, val in (("q", q), ("v", v), ("e", e_), ("xi", xi_), ("tau", tau)):
                hist[key][rows, k] = val[rows]
        e2 = e_ * e_
        if any_dead:
            e2_sum[alive] += e2[alive]
            e2_last[alive] = e2[alive]
            np.maximum(peak, np.where(alive[:, None], np.abs(tau), 0.0), out=peak)
            samples[alive] += 1
        else:
            e2_sum += e2
            e2_last[:] = e2
            np.maximum(peak, np.abs(tau), out=peak)
            samples += 1
        if k == 0:
            e2_first[:] = e2
        np.multiply(ab, re, out=t2)
        np.add(t2[:, :n], t2[:, n:], out=r_)
        if k == n_ticks:
            break
        # --- the plant over one period, torque held: substeps of classical RK4 ---
        for _ in range(substeps):
            a1 = f(q, v)
            q2 = q + half * v
            v2 = v + half * a1
            a2 = f(q2, v2)
            q3 = q + half * v2
            v3 = v + half * a2
            a3 = f(q3, v3)
            q4 = q + dt * v3
            v4 = v + dt * a3
            a4 = f(q4, v4)
            q = q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        # whole-batch checks first (cheap); per member only when something is wrong
        if np.isfinite(q).all() and np.isfinite(v).all() and np.abs(v).max() <= max_velocity:
            stop = None
        else:
            bad = ~(np.isfinite(q).all(axis=1) & np.isfinite(v).all(axis=1))
            fast = np.abs(v).max(axis=1) > max_velocity
            stop = (bad | fast) & alive
        if stop is not None and stop.any():
            t_next = t_out[k + 1]
            for i in np.flatnonzero(stop):
                messages[i] = (
                    f"the state became non-finite at t = {t_next:.6g} s" if bad[i] else
                    f"the run diverged at t = {t_next:.6g} s: a joint speed reached "
                    f"{np.max(np.abs(v[i])):.3g} rad/s (> {max_velocity:g} rad/s)"
                )
            alive &= ~stop
            any_dead = True
        if any_dead:  # stopped members stay at their last good state
            q[~alive], v[~alive] = q_keep[~alive], v_keep[~alive]
            q_keep[alive], v_keep[alive] = q[alive], v[alive]
            if not alive.any():
                break
        if progress is not None and k % 1000 == 0:
            progress(float(t_out[k]))
    # --- summaries, back in the caller's order ---
    inv = np.empty(B, dtype=int)
    inv[np.array(order)] = np.arange(B)
    T = (samples - 1) * h
    with np.errstate(invalid="ignore", divide="ignore"):
        integral = h * (e2_sum - 0.5 * (e2_first + e2_last))
        rms = np.sqrt(integral / T[:, None])
    final_q = np.where(alive[:, None], q, q_keep)
    final_v = np.where(alive[:, None], v, v_keep)
    meta: dict[str, object] = {
        "robot": base.name,
        "robot_source": base.source,
        "joint_names": base.joint_names,
        "controller": controller.describe(),
        "trajectory": trajectory.describe(),
        "duration": float(t_out[n_ticks]),
        "clip": bool(clip),
        "mode": "sampled",
        "rate": rate,
        "substeps": substeps,
        "integrator": {"method": "RK4", "step": dt, "substeps": substeps},
        "batch": {"size": B, "num_threads": nt,
                  "plant_calls_per_stage": len(plant_groups.segments),
                  "feedforward_calls_per_tick": len(model_groups.segments)},
        "boundtrack_version": __version__,
    }
    meta.update(metadata or {})
    member_meta = []
    for j in inv:
        mm = sorted_members[j]
        fi = mm.filter_init if mm.filter_init is not None else filter_init
        member_meta.append({
            "effort_limit": models[j].effort_limit.tolist(),
            "friction": models[j].friction.tolist(),
            "plant_friction": plants[j].friction.tolist(),
            "controller": dict(controller.describe(), gains=gains[j].to_dict()),
            "q0": q_init[j].tolist(),
            "v0": v_init[j].tolist(),
            "filter_init": filter_init_metadata(fi),
        })
    out = BatchRun(
        t=t_out,
        q_des=tq[:n_hist],
        qd_des=tv[:n_hist],
        q_final=final_q[inv],
        v_final=final_v[inv],
        rms=rms[inv],
        peak_torque=peak[inv],
        samples=samples[inv],
        success=alive[inv].copy(),
        messages=[messages[j] for j in inv],
        metadata=meta,
        member_metadata=member_meta,
    )
    if hist is not None:
        for key, val in hist.items():
            setattr(out, key, val[inv])
    return out
