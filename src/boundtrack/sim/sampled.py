"""Sampled-data control: Eq. (14) computed at a fixed rate, torque held between samples.

A real controller runs at a fixed period h = 1/rate (1 kHz, say): it reads the joint angles at
t_k = k h, computes a torque and holds it until t_k+1 (zero-order hold). :class:`SampledController`
is that controller, stateful and independent of the simulator: ``reset()`` then one
``compute(t_k, q_k) -> tau_k`` per tick, as a robot's control loop would call it.
:func:`simulate_sampled` closes the loop on the model, integrating the plant between samples
(optionally a plant other than the controller's model, read through a measurement of q).

One tick k (the exact arithmetic, in this order; element-wise on nv-vectors, "sat" the
controller's saturation; a batched reimplementation doing the same operations in the same order
reproduces these runs to the last bit):

1. q_d, q̇d, q̈d = row k of ``trajectory.evaluate_many(np.arange(N + 1) / rate)`` (tabulated at
   reset over the horizon; outside it, or between grid times, ``trajectory.evaluate(t)``);
2. e_k = Robot.difference(q_k, q_d)  (q_d - q_k for joints without continuous ones);
3. on the first tick after ``reset()``: r_0 = ``LinearFilter.initial_state(e_0, filter_init)``;
4. xi_k = U * e_k - r_k   (Eq. (12));
5. tau_k = (rnea(q_k, q̇d, q̈d) + F_v * q̇d) + (K_p * sat(e_k, K_e) + K_d * sat(xi_k, K_xi))
   (Eq. (14); the F_v term is skipped when F_v = 0); with clipping, tau_k = min(max(tau_k,
   -tau_M), tau_M). The feedback is formed on the stacked 2 nv-vectors [e | xi]:
   s = [K_p | K_d] * sat([K_e | K_xi] * [e | xi]) (for atan and tanh, sat(sigma x) = f(sigma x)
   in place; other saturations call ``sat.func([e | xi], [K_e | K_xi])``), then s[:nv] + s[nv:];
6. r_k+1 = a * r_k + b * e_k with a = exp(-U h), b = (1 - a) * U: the filter r' = U (U e - r)
   advanced exactly over the period with e held (``LinearFilter.discrete_step``, the same
   operations), formed as p = [a | b] * [r | e], r_k+1 = p[:nv] + p[nv:].

The plant x = (q, q̇) is integrated over each period with tau_k held, by ``substeps`` fixed steps
of the classical Runge-Kutta method, dt = h / substeps, f(q, v) = (v, aba(q, v, tau - F_v * v))
(Pinocchio's ABA in its WORLD convention, as ``abaInParallel`` computes it):

    a1 = f(q, v);  q2 = q + dt/2 * v;   v2 = v + dt/2 * a1;  a2 = f(q2, v2)
    q3 = q + dt/2 * v2;  v3 = v + dt/2 * a2;  a3 = f(q3, v3)
    q4 = q + dt * v3;    v4 = v + dt * a3;    a4 = f(q4, v4)
    q <- q + dt/6 * (v + 2 * v2 + 2 * v3 + v4);  v <- v + dt/6 * (a1 + 2 * a2 + 2 * a3 + a4)

(with 2 * v2 etc. evaluated left to right as written; tau - F_v * v is just tau when F_v = 0).
Continuous joints are integrated in their angle, and Pinocchio receives (cos, sin) through
:meth:`Robot.configuration`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from .._checks import check_dof, check_duration, check_rate, check_substeps, initial_vector
from .._version import __version__
from ..control.law import TrackingController
from ..control.trajectories import Trajectory
from ..errors import InputError, SimulationError
from ..model.robot import Robot
from . import kernels
from .run import Run, filter_init_metadata, setting_metadata

#: Saturations computed in place, without temporaries: name -> ufunc of sigma * x.
INPLACE_SATURATIONS = {"atan": np.arctan, "tanh": np.tanh}


class SampledController:
    """Eq. (14) at a fixed rate with the filter discretized exactly (see the module docstring).

    Parameters
    ----------
    controller:
        The continuous-time law (gains, saturation, robot).
    trajectory:
        q_d(t); ``horizon`` [s] tabulates it on the tick grid at construction so a tick only
        reads a row.
    rate:
        Control rate [Hz]; the period h = 1/rate [s] is the hold time of each torque.
    filter_init:
        r(0) from e(0): ``"zero"``, ``"steady"`` or a vector [rad/s] (see
        :meth:`LinearFilter.initial_state`).
    clip:
        Saturate each torque at the robot's effort limit tau_M [N.m].
    """

    def __init__(
        self,
        controller: TrackingController,
        trajectory: Trajectory,
        rate: float = 1000.0,
        *,
        filter_init: str | np.ndarray = "zero",
        clip: bool = False,
        horizon: float | None = None,
    ) -> None:
        check_rate(rate)
        robot = controller.robot
        check_dof(trajectory, robot)
        self.controller = controller
        self.trajectory = trajectory
        self.robot = robot
        self.rate = float(rate)
        self.period = 1.0 / self.rate
        self.filter_init = filter_init
        self.clip = bool(clip)
        n = robot.nv
        self.n = n
        u = controller.filter.u
        self._u = u
        self._a = np.exp(-u * self.period)
        self._b = (1.0 - self._a) * u
        self._sat = controller.saturation
        self._fv = robot.friction
        self._has_friction = bool(np.any(robot.friction != 0.0))
        self._table: tuple[list[np.ndarray], ...] | None = None
        self._n_table = 0
        # One work buffer w = [r | e | xi] (3 nv): [e | xi] is the saturation's argument and
        # [r | e] the filter update's, so each is one vector operation over 2 nv values.
        self._w = np.zeros(3 * n)
        self.r, self.e, self.xi = self._w[:n], self._w[n : 2 * n], self._w[2 * n :]
        self.q_des = np.zeros(n)
        self.qd_des = np.zeros(n)
        self._started = False
        if horizon is not None:
            self.tabulate(horizon)
        self.compute = self._build_tick()
        self.reset()

    def tabulate(self, horizon: float) -> None:
        """Tabulate q_d, q̇d, q̈d (and F_v q̇d) at t_k = k / rate for k = 0 .. ceil(horizon rate)."""
        if not (np.isfinite(horizon) and horizon >= 0):
            raise InputError(f"horizon must be a non-negative number of seconds, got {horizon!r}")
        n_ticks = int(np.ceil(horizon * self.rate - 1e-9)) + 1
        t = np.arange(n_ticks) / self.rate
        qd, vd, ad = self.trajectory.evaluate_many(t)
        qd, vd, ad = (np.ascontiguousarray(x, dtype=float) for x in (qd, vd, ad))
        fvvd = vd * self._fv if self._has_friction else vd
        self._table = (list(qd), list(vd), list(ad), list(fvvd))
        self._n_table = n_ticks
        if hasattr(self, "compute"):
            self.compute = self._build_tick()

    def reset(self) -> None:
        """Forget the filter state: the next :meth:`compute` starts the filter from e(0)."""
        self._started = False
        self.r[:] = 0.0

    def _start(self, e: np.ndarray) -> None:
        self.r[:] = self.controller.filter.initial_state(e.copy(), self.filter_init)
        self._started = True

    def _build_tick(self) -> Callable[[float, np.ndarray], np.ndarray]:
        """The tick as a closure over its arrays (no attribute look-ups on the hot path)."""
        n, robot, ctrl = self.n, self.robot, self
        g = self.controller.gains
        u = self._u
        sig2 = np.concatenate((g.ke, g.kxi))
        k2 = np.concatenate((g.kp, g.kd))
        ab = np.concatenate((self._a, self._b))
        w = self._w
        r, e, xi = self.r, self.e, self.xi
        z, re = w[n:], w[: 2 * n]
        s = np.empty(2 * n)
        se, sx = s[:n], s[n:]
        t2 = np.empty(2 * n)
        t2a, t2b = t2[:n], t2[n:]
        fb = np.empty(n)
        inplace = INPLACE_SATURATIONS.get(self._sat.name)
        satfunc = self._sat.func
        lim, neg_lim = robot.effort_limit, -robot.effort_limit
        clip, friction = self.clip, self._has_friction
        model, data = robot.model, robot.data
        identity = robot.identity_chart
        difference, configuration = robot.difference, robot.configuration
        rate = self.rate
        table, n_table = self._table, self._n_table
        tq, tv, ta, tf = table if table is not None else ([], [], [], [])
        evaluate, fv = self.trajectory.evaluate, self._fv
        rnea, subtract, multiply, add = pin.rnea, np.subtract, np.multiply, np.add
        # np.dtype(np.float64) is the native float64 dtype singleton: compared with ``is``
        ndarray, asarray, f64 = np.ndarray, np.asarray, np.dtype(np.float64)

        def compute(t: float, q: np.ndarray) -> np.ndarray:
            """The torque tau_k [N.m] to hold over [t, t + h) from the joint angles ``q`` [rad]
            at time ``t`` [s] (steps 1-6 of the module docstring). Returns a new array."""
            if q.__class__ is not ndarray or q.dtype is not f64:
                q = asarray(q, dtype=float)  # a list or another dtype from the caller
            x = t * rate
            k = int(x + 0.5)
            if k < n_table and abs(x - k) < 1e-6 and k >= 0:
                qd, vd, ad, fvvd = tq[k], tv[k], ta[k], tf[k]
            else:
                qd, vd, ad = evaluate(t)
                fvvd = vd * fv
            ctrl.q_des, ctrl.qd_des = qd, vd
            if identity:
                subtract(qd, q, out=e)
                config = q
            else:
                e[:] = difference(q, qd)
                config = configuration(q)
            if not ctrl._started:
                ctrl._start(e)
            multiply(u, e, out=xi)
            subtract(xi, r, out=xi)
            tau = rnea(model, data, config, vd, ad)
            if friction:
                add(tau, fvvd, out=tau)
            if inplace is not None:
                multiply(sig2, z, out=s)
                inplace(s, out=s)
            else:
                s[:] = satfunc(z, sig2)
            multiply(k2, s, out=s)
            add(se, sx, out=fb)
            add(tau, fb, out=tau)
            if clip:
                np.maximum(tau, neg_lim, out=tau)
                np.minimum(tau, lim, out=tau)
            # r_k+1 = a r_k + b e_k (exact zero-order hold of e over the period)
            multiply(ab, re, out=t2)
            add(t2a, t2b, out=r)
            return tau

        code = kernels.saturation_code(self._sat)
        if not identity or code is None or not kernels.enabled():
            return compute
        # The same tick with steps 2 and 4-6 in one compiled loop (boundtrack.sim.kernels).
        kernel = kernels.compiled("tick")
        p = kernels.parameters(u, g.ke, g.kxi, g.kp, g.kd, self._a, self._b, lim)
        fl = kernels.flags(code, friction, clip)

        def compute_compiled(t: float, q: np.ndarray) -> np.ndarray:
            if not ctrl._started or type(q) is not ndarray or q.dtype is not f64:
                return compute(t, q)  # the first tick starts the filter; odd inputs
            x = t * rate
            k = int(x + 0.5)
            if k < n_table and abs(x - k) < 1e-6 and k >= 0:
                qd, vd, ad, fvvd = tq[k], tv[k], ta[k], tf[k]
            else:
                qd, vd, ad = evaluate(t)
                fvvd = vd * fv
            ctrl.q_des, ctrl.qd_des = qd, vd
            tau = rnea(model, data, q, vd, ad)  # checks the size of q
            kernel(tau, q, qd, fvvd, w, p, fl)
            return tau

        compute_compiled.__doc__ = compute.__doc__
        return compute_compiled


def _rk4_stepper(robot, dt: float, substeps: int):  # noqa: ANN202
    """The RK4 integrator of the module docstring as a closure over the model (the F_v v terms
    are skipped when F_v = 0; the configuration map is skipped without continuous joints)."""
    model, data, fv = robot.model, robot.data, robot.friction
    friction = bool(np.any(fv != 0.0))
    cfg = (lambda x: x) if robot.identity_chart else robot.configuration
    # ABA in Pinocchio's WORLD convention, the one pinocchio.abaInParallel uses, so that
    # boundtrack.sim.batch reproduces these runs to the last bit (and no slower than LOCAL here)
    world = pin.Convention.WORLD
    aba = pin.aba
    half, sixth = 0.5 * dt, dt / 6.0

    def step(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        for _ in range(substeps):
            if friction:
                a1 = aba(model, data, cfg(q), v, tau - fv * v, world)
                q2 = q + half * v
                v2 = v + half * a1
                a2 = aba(model, data, cfg(q2), v2, tau - fv * v2, world)
                q3 = q + half * v2
                v3 = v + half * a2
                a3 = aba(model, data, cfg(q3), v3, tau - fv * v3, world)
                q4 = q + dt * v3
                v4 = v + dt * a3
                a4 = aba(model, data, cfg(q4), v4, tau - fv * v4, world)
            else:
                a1 = aba(model, data, cfg(q), v, tau, world)
                q2 = q + half * v
                v2 = v + half * a1
                a2 = aba(model, data, cfg(q2), v2, tau, world)
                q3 = q + half * v2
                v3 = v + half * a2
                a3 = aba(model, data, cfg(q3), v3, tau, world)
                q4 = q + dt * v3
                v4 = v + dt * a3
                a4 = aba(model, data, cfg(q4), v4, tau, world)
            q = q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q, v

    return step


def simulate_sampled(
    controller: TrackingController,
    trajectory: Trajectory,
    duration: float,
    *,
    rate: float = 1000.0,
    substeps: int = 1,
    q0: object = None,
    v0: object = None,
    filter_init: str | np.ndarray = "zero",
    clip: bool = False,
    plant: Robot | None = None,
    measure: Callable[[np.ndarray], np.ndarray] | None = None,
    max_velocity: float = 1e3,
    progress: Callable[[float], None] | None = None,
    metadata: dict[str, object] | None = None,
) -> Run:
    """Simulate sampled-data control at ``rate`` [Hz] for ``duration`` [s] (a whole number of
    periods, rounded to the nearest) from q(0) = ``q0`` [rad], q̇(0) = ``v0`` [rad/s].

    The run holds one sample per tick t_k = k / rate, k = 0 .. N: the state at t_k and the torque
    tau_k the controller computed there (held over the next period). ``substeps`` RK4 steps
    integrate the plant per period. Divergence (a non-finite state or a joint speed above
    ``max_velocity`` [rad/s]) raises :class:`SimulationError` with the run up to there.
    Returns a :class:`Run` with ``metadata["mode"] == "sampled"``.

    ``plant`` is the robot integrated (default: the controller's own, whose model the
    feedforward uses); it must have the controller's joints, and may differ in masses,
    inertias, friction or a payload (a model error the controller does not know of). With a
    plant, ``metadata["plant_friction"]`` records its F_v. ``measure`` maps the true joint angles
    [rad] to what the controller reads (an encoder's quantization and noise, e.g.
    :class:`boundtrack.sweep.Encoder`); it is called once per tick, in order, and is not reset
    here (describe it in ``metadata``). With a ``measure`` the run's ``e`` is still the true
    error q_d (-) q, not the measured one the controller acted on.
    """
    robot = controller.robot
    if plant is not None and plant.joint_names != robot.joint_names:
        raise InputError(
            f"the plant's joints {plant.joint_names} differ from the controller's "
            f"{robot.joint_names}"
        )
    body = robot if plant is None else plant
    check_duration(duration)
    substeps = check_substeps(substeps)
    n = robot.nv
    ctrl = SampledController(controller, trajectory, rate, filter_init=filter_init, clip=clip,
                             horizon=duration)
    n_ticks = max(1, int(round(duration * ctrl.rate)))
    h = ctrl.period
    dt = h / substeps
    q = initial_vector(q0, n, "q0", "rad")
    v = initial_vector(v0, n, "v0", "rad/s")
    q_init, v_init = q.copy(), v.copy()
    stepper = _rk4_stepper(body, dt, substeps)
    cols = {k: np.empty((n_ticks + 1, n)) for k in ("q", "v", "q_des", "qd_des", "e", "xi", "tau")}
    t_out = np.arange(n_ticks + 1) / ctrl.rate
    failure = ""
    k = 0
    for k in range(n_ticks + 1):
        if measure is None:
            tau = ctrl.compute(float(t_out[k]), q)
            cols["e"][k] = ctrl.e
        else:  # the controller acts on the reading; the run keeps the true error
            tau = ctrl.compute(float(t_out[k]), measure(q))
            cols["e"][k] = body.difference(q, ctrl.q_des)
        cols["q"][k], cols["v"][k], cols["tau"][k] = q, v, tau
        cols["q_des"][k], cols["qd_des"][k] = ctrl.q_des, ctrl.qd_des
        cols["xi"][k] = ctrl.xi
        if k == n_ticks:
            break
        q, v = stepper(q, v, tau)
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            failure = f"the state became non-finite at t = {t_out[k + 1]:.6g} s"
        elif np.abs(v).max() > max_velocity:
            failure = (
                f"the run diverged at t = {t_out[k + 1]:.6g} s: a joint speed reached "
                f"{np.max(np.abs(v)):.3g} rad/s (> {max_velocity:g} rad/s)"
            )
        if failure:
            k += 1
            break
        if progress is not None and k % 1000 == 0:
            progress(float(t_out[k]))
    m = k if failure else n_ticks + 1
    meta: dict[str, object] = {
        **setting_metadata(controller, trajectory),
        "duration": float(t_out[n_ticks]),
        "q0": q_init.tolist(),
        "v0": v_init.tolist(),
        "filter_init": filter_init_metadata(filter_init),
        "clip": bool(clip),
        "mode": "sampled",
        "rate": ctrl.rate,
        "substeps": substeps,
        "integrator": {"method": "RK4", "step": dt, "substeps": substeps},
        "boundtrack_version": __version__,
    }
    if plant is not None:
        meta["plant_friction"] = plant.friction.tolist()
    meta.update(metadata or {})
    run = Run(t=t_out[:m], metadata=meta, **{key: val[:m] for key, val in cols.items()})
    if failure:
        run.success, run.message = False, failure
        raise SimulationError(failure, time=float(t_out[min(k, n_ticks)]), run=run)
    return run
