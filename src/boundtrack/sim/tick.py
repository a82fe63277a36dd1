"""One controller tick for B >= 1 members on (B, n) arrays: the law of Eq. (14) and the filter.

:class:`Law` evaluates tau = Eq. (14) (then the optional clip at tau_M) for B members at once;
:class:`Tick` is one sampled-data controller period around it: the error on the robot's chart,
the filter output xi = U e - r (Eq. (12)), the law, and the exact zero-order-hold filter update
r <- a r + b e (a = exp(-U h), b = (1 - a) U). A single run is B = 1. Every simulator calls these:
the sampled and batched drivers a :class:`Tick`, the continuous-time right-hand side a
:class:`Law`. How the law is computed is decided once, when a Law is built, from what the
controllers are (see docs/architecture.md for the table):

- ``custom``: a controller whose class overrides ``torque``, ``torque_many`` or ``feedback``:
  each member's own ``torque`` / ``torque_many`` is called.
- ``numpy``: the library's law, :func:`~boundtrack.control.law.bounded_feedback` on (B, n)
  arrays plus one (batched) RNEA, with each member's saturation function (members with the same
  saturation object evaluated together).
- ``compiled``: the same operations in :func:`~boundtrack.sim.kernels.tick_feedback`, taken only
  for the built-in saturation functions (by identity), arms without continuous joints, and numba.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from ..control.law import TrackingController, bounded_feedback, law_result
from ..control.trajectories import Trajectory
from ..errors import BoundtrackError, InputError, SimulationError
from ..model.dynamics import friction_torque
from ..model.robot import Robot
from . import kernels
from .groups import ModelGroups


def _stack(values: list[np.ndarray], single: bool) -> np.ndarray:
    """Per-member (n,) vectors as a (B, n) array, or the one (n,) vector when ``single``."""
    if single:
        return np.ascontiguousarray(values[0], dtype=float)
    return np.ascontiguousarray(np.array(values, dtype=float))


class Law:
    """tau = Eq. (14) for B members (then clipped at tau_M when ``clip``); see the module doc.

    ``controllers`` are the members' controllers (one per member, B = len); they share the
    joints. Arrays passed to :meth:`torque` are (n,) when B = 1 and (B, n) otherwise.
    """

    def __init__(self, controllers: Sequence[TrackingController], *, clip: bool = False,
                 num_threads: int = 1) -> None:
        ctrls = list(controllers)
        if not ctrls:
            raise InputError("a law needs at least one controller")
        base = ctrls[0]
        self.controllers, self.size, self.n = ctrls, len(ctrls), base.robot.nv
        self.single = self.size == 1
        self.clip = bool(clip)
        self.saturation = base.saturation
        robots = [c.robot for c in ctrls]
        self.lim = _stack([r.effort_limit for r in robots], self.single)
        self.neg_lim = -self.lim
        self.kind = "custom" if any(c.overrides_law for c in ctrls) else "numpy"
        groups: dict[int, list[int]] = {}
        for i, c in enumerate(ctrls):
            groups.setdefault(id(c.saturation), []).append(i)
        #: (saturation, member rows) for each saturation object of the members.
        self.saturations = [(ctrls[rows[0]].saturation, np.array(rows)) for rows in
                            groups.values()]
        g = [c.gains for c in ctrls]
        self.kp, self.kd, self.ke, self.kxi, self.u = (
            _stack([getattr(x, k) for x in g], self.single) for k in ("kp", "kd", "ke", "kxi", "u"))
        self.fv = _stack([r.friction for r in robots], self.single)
        dry = [c.compensate_coulomb and c.robot.has_coulomb for c in ctrls]
        #: F_c of the members that compensate dry friction (0 for the others), or None.
        self.fc = _stack([c.robot.coulomb * d for c, d in zip(ctrls, dry)], self.single) if any(
            dry) else None
        vs = [[c.robot.coulomb_velocity] for c in ctrls]
        self.vs = vs[0][0] if self.single else np.array(vs, dtype=float)
        self.friction = bool(np.any(self.fv != 0.0)) or self.fc is not None
        self.identity_chart = base.robot.identity_chart
        self._single_model = (base.robot.model, base.robot.data)
        self._groups = None if self.single else ModelGroups(robots, num_threads)

    def friction_feedforward(self, vd: np.ndarray) -> np.ndarray:
        """F_v q̇d (+ F_c tanh(q̇d / v_s) for members compensating dry friction) [N.m]."""
        return friction_torque(self.fv, self.fc, self.vs, vd)

    @property
    def feedforward_calls(self) -> int:
        """Batched RNEA calls per evaluation (one per group of members sharing a model)."""
        return 1 if self._groups is None else len(self._groups.segments)

    @functools.cached_property
    def code(self) -> np.ndarray | None:
        """The compiled kernels' saturation code per member, None where they do not apply.

        Asked for on first use, not when the Law is built: loading the kernels imports numba
        (~1 s), which a law that never ticks (a continuous run on a few joints) does not need.
        """
        if self.kind != "numpy" or not self.identity_chart or not kernels.enabled():
            return None
        codes = [kernels.saturation_code(c.saturation) for c in self.controllers]
        return None if any(c is None for c in codes) else np.array(codes, dtype=float)

    @property
    def compiled(self) -> bool:
        """Whether the compiled kernels compute this law (see the module docstring)."""
        return self.code is not None

    def feedforward(self, config: np.ndarray, vd: np.ndarray, ad: np.ndarray,
                    out: np.ndarray | None = None) -> np.ndarray:
        """rnea(q, q̇d, q̈d) per member [N.m] (F_v q̇d not added): one (batched) RNEA call."""
        if self.single:
            model, data = self._single_model
            return pin.rnea(model, data, config, vd, ad)
        out = np.empty((self.size, self.n)) if out is None else out
        self._groups.rnea(config, np.broadcast_to(vd, out.shape), np.broadcast_to(ad, out.shape),
                          out)
        return out

    def torque(self, config: np.ndarray, e: np.ndarray, xi: np.ndarray, vd: np.ndarray,
               ad: np.ndarray, fvvd: np.ndarray | None = None) -> np.ndarray:
        """Eq. (14) at Pinocchio configurations ``config`` [N.m], clipped when asked.

        ``vd``, ``ad`` (n,) are shared by the members; ``fvvd`` is the friction feedforward
        (:meth:`friction_feedforward`) if already formed.
        """
        if self.kind == "custom":
            tau = self._custom(config, e, xi, vd, ad)
        else:
            tau = self.feedforward(config, vd, ad)
            if self.friction:
                tau = tau + (self.friction_feedforward(vd) if fvvd is None else fvvd)
            tau = tau + self.feedback(e, xi)
        if self.clip:
            tau = np.minimum(np.maximum(tau, self.neg_lim), self.lim)
        return tau

    def feedback(self, e: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """K_p Sat(e, K_e) + K_d Sat(xi, K_xi) [N.m], each member with its own saturation."""
        if len(self.saturations) == 1:
            return bounded_feedback(self.saturation, self.kp, self.kd, self.ke, self.kxi, e, xi)
        out = np.empty_like(e)
        for sat, rows in self.saturations:
            out[rows] = bounded_feedback(sat, self.kp[rows], self.kd[rows], self.ke[rows],
                                         self.kxi[rows], e[rows], xi[rows])
        return out

    def _custom(self, config: np.ndarray, e: np.ndarray, xi: np.ndarray, vd: np.ndarray,
                ad: np.ndarray) -> np.ndarray:
        """Each member's own law: ``torque`` for one member, ``torque_many`` on its rows, each
        result checked (:func:`checked_torque`)."""
        if self.single:
            c = self.controllers[0]
            return checked_torque(user_law(c, "torque", config, e, xi, vd, ad), c, "torque",
                                  (self.n,), config)
        out = np.empty((self.size, self.n))
        rows: dict[int, list[int]] = {}
        for i, c in enumerate(self.controllers):
            rows.setdefault(id(c), []).append(i)
        for idx in rows.values():
            c, k = self.controllers[idx[0]], len(idx)
            if c.torque_row_by_row:
                for i in idx:  # torque_many would call torque row by row: check each row
                    out[i] = checked_torque(user_law(c, "torque", config[i], e[i], xi[i], vd, ad),
                                            c, "torque", (self.n,), config[i])
                continue
            out[idx] = checked_torque(
                user_law(c, "torque_many", config[idx], e[idx], xi[idx], np.tile(vd, (k, 1)),
                         np.tile(ad, (k, 1))), c, "torque_many", (k, self.n), config[idx])
        return out


def user_law(controller: TrackingController, method: str, *args: np.ndarray) -> object:
    """``controller.<method>(*args)`` of a user's law; an exception it raises (other than
    boundtrack's own) becomes a :class:`SimulationError` naming the class and the method, with
    the exception as its cause, so the simulator ends the run there and keeps the data before."""
    try:
        return getattr(controller, method)(*args)
    except BoundtrackError:
        raise
    except Exception as exc:
        raise SimulationError(f"the law {type(controller).__qualname__}.{method} raised "
                              f"{type(exc).__name__}: {exc}") from exc


def checked_torque(tau: object, controller: TrackingController, method: str,
                   shape: tuple[int, ...], config: np.ndarray) -> np.ndarray:
    """A user law's torque as a float array of ``shape``, else an error naming the law's class,
    the method and what is wrong: :class:`InputError` for a result of another shape or type,
    :class:`SimulationError` for a NaN or infinite torque (with the joint and configuration)."""
    law = f"{type(controller).__qualname__}.{method}"
    out = law_result(tau, controller, method, shape)
    finite = np.isfinite(out)
    if not finite.all():
        row, j = (int(x[0]) for x in np.nonzero(~finite.reshape(-1, shape[-1])))
        q = np.asarray(config, dtype=float).reshape(-1, np.shape(config)[-1])[row]
        raise SimulationError(
            f"the law {law} returned a non-finite torque, {out.reshape(-1, shape[-1])[row, j]} "
            f"on joint {controller.robot.joint_names[j]!r}, at the configuration q = "
            f"{np.array2string(q, precision=6)}")
    return out


class Tick:
    """One sampled-data period of B controllers: ``compute(t, q) -> tau`` (see module doc).

    ``trajectory`` is tabulated at t_k = k / rate for k = 0 .. ceil(horizon rate) (other times
    evaluate it); ``filter_init`` is one mode for all members or one per member (``"zero"``,
    ``"steady"`` or a vector r(0) [rad/s]). ``compute`` takes the joint angles q (n,) or (B, n)
    [rad] at time t [s]; after it, ``e``, ``xi``, ``q_des``, ``qd_des`` hold that tick's values.
    With B = 1 it returns a new array; with B > 1 a buffer overwritten by the next call.
    """

    def __init__(self, law: Law, trajectory: Trajectory, rate: float, *,
                 filter_init: str | np.ndarray | Sequence[object] = "zero",
                 horizon: float | None = None) -> None:
        self.law, self.trajectory = law, trajectory
        self.rate, self.period = float(rate), 1.0 / float(rate)
        self.size, self.n, self.single = law.size, law.n, law.single
        self.chart: Robot = law.controllers[0].robot
        modes = filter_init if isinstance(filter_init, list | tuple) else [filter_init] * law.size
        if len(modes) != law.size:
            raise InputError(f"{len(modes)} filter initial states for {law.size} members")
        self.filter_init = list(modes)
        self.a = np.exp(-law.u * self.period)
        self.b = (1.0 - self.a) * law.u
        m = self.size * self.n
        self.w = np.zeros((3, m))  # rows [r | e | xi], member-major
        shape = (self.n,) if self.single else (self.size, self.n)
        self.r, self.e, self.xi = (self.w[i].reshape(shape) for i in range(3))
        self.q_des = np.zeros(self.n)
        self.qd_des = np.zeros(self.n)
        self.started = False
        self._table: tuple[np.ndarray, ...] | None = None
        self._n_table = 0
        if horizon is not None:
            self.tabulate(horizon)
        self.compute = self._build()

    def tabulate(self, horizon: float) -> None:
        """Tabulate q_d, q̇d, q̈d (and F_v q̇d) at t_k = k / rate for k = 0 .. ceil(horizon rate)."""
        if not (np.isfinite(horizon) and horizon >= 0):
            raise InputError(f"horizon must be a non-negative number of seconds, got {horizon!r}")
        n_ticks = int(np.ceil(horizon * self.rate - 1e-9)) + 1
        t = np.arange(n_ticks) / self.rate
        qd, vd, ad = (np.ascontiguousarray(x, dtype=float)
                      for x in self.trajectory.evaluate_many(t))
        self._table = (qd, vd, ad)
        self._n_table = n_ticks
        if hasattr(self, "compute"):
            self.compute = self._build()

    @property
    def table(self) -> tuple[np.ndarray, ...] | None:
        """(q_d, q̇d, q̈d) at the tick times, rows k = 0 .. N (None before :meth:`tabulate`)."""
        return self._table

    def reset(self) -> None:
        """Forget the filter state: the next :meth:`compute` starts the filter from e(0)."""
        self.started = False
        self.w[0] = 0.0

    def _start(self) -> None:
        """r(0) of each member from its e(0) (:meth:`LinearFilter.initial_state`)."""
        ctrls = self.law.controllers
        if self.single:
            self.r[:] = ctrls[0].filter.initial_state(self.e.copy(), self.filter_init[0])
        else:
            for i, c in enumerate(ctrls):
                self.r[i] = c.filter.initial_state(self.e[i].copy(), self.filter_init[i])
        self.started = True

    def reference(self) -> Callable[[float], tuple[np.ndarray, ...]]:
        """t [s] -> (q_d, q̇d, q̈d, F_v q̇d or None): a table row on the tick grid, else evaluated."""
        rate, n_table, evaluate = self.rate, self._n_table, self.trajectory.evaluate
        tq, tv, ta, tf = self._rows()

        def at(t: float) -> tuple[np.ndarray, ...]:
            x = t * rate
            k = int(x + 0.5)
            if k < n_table and abs(x - k) < 1e-6 and k >= 0:
                return tq[k], tv[k], ta[k], tf[k]
            qd, vd, ad = evaluate(t)
            return qd, vd, ad, None

        return at

    def _rows(self) -> tuple[list, list, list, list]:
        """The table as lists of row arrays (a list index is cheaper than a row view), with
        F_v q̇d per row for one member with friction (None entries otherwise)."""
        if self._table is None:
            return [], [], [], []
        tq, tv, ta = (list(x) for x in self._table)
        law = self.law
        tf = (list(law.friction_feedforward(self._table[1])) if (self.single and law.friction)
              else [None] * len(tv))
        return tq, tv, ta, tf

    def _build(self) -> Callable[[float, np.ndarray], np.ndarray]:
        """The tick as a closure over its arrays (no attribute look-ups on the hot path)."""
        if self.law.compiled:
            return self._build_compiled()
        return self._build_numpy()

    def _build_numpy(self) -> Callable[[float, np.ndarray], np.ndarray]:
        law, chart, ref, tick = self.law, self.chart, self.reference(), self
        u, a, b, r, e, xi = law.u, self.a, self.b, self.r, self.e, self.xi
        identity, config_of = chart.identity_chart, chart.configuration
        difference = chart.difference
        shape = (self.n,) if self.single else (self.size, self.n)

        def compute(t: float, q: np.ndarray) -> np.ndarray:
            """tau_k [N.m] to hold over [t, t + h) from the joint angles ``q`` [rad] at ``t``."""
            q = np.asarray(q, dtype=float)
            if q.shape != shape:
                raise InputError(f"the tick reads joint angles of shape {shape}, got {q.shape}")
            qd, vd, ad, fvvd = ref(t)
            tick.q_des, tick.qd_des = qd, vd
            if identity:
                np.subtract(qd, q, out=e)
            else:
                e[...] = difference(q, qd)
            if not tick.started:
                tick._start()
            np.multiply(u, e, out=xi)
            np.subtract(xi, r, out=xi)  # xi_k = U e_k - r_k (Eq. (12))
            tau = law.torque(q if identity else config_of(q), e, xi, vd, ad, fvvd)
            np.add(a * r, b * e, out=r)  # r_k+1: exact zero-order hold of e over the period
            return tau

        return compute

    def _build_compiled(self) -> Callable[[float, np.ndarray], np.ndarray]:
        """The same tick with the element-wise steps in :func:`kernels.tick_feedback`."""
        if self.single:
            return self._build_compiled_single()
        law, ref, tick, w = self.law, self.reference(), self, self.w
        kernel = kernels.compiled("tick")
        p = kernels.parameters(law.u, law.ke, law.kxi, law.kp, law.kd, self.a, self.b, law.lim,
                               np.repeat(law.code, self.n))
        fl = kernels.flags(0, law.friction, law.clip)
        shape = (self.size, self.n)
        buf = np.empty(shape)
        flat, e = buf.reshape(-1), self.e
        zeros = np.zeros(self.size * self.n)

        def compute_compiled(t: float, q: np.ndarray) -> np.ndarray:
            q = np.ascontiguousarray(q, dtype=float)
            if q.shape != shape:
                raise InputError(f"the tick reads joint angles of shape {shape}, got {q.shape}")
            qd, vd, ad, _ = ref(t)
            tick.q_des, tick.qd_des = qd, vd
            if not tick.started:
                np.subtract(qd, q, out=e)
                tick._start()
            law.feedforward(q, vd, ad, out=buf)
            fvvd = law.friction_feedforward(vd).reshape(-1) if law.friction else zeros
            kernel(flat, q.reshape(-1), qd, fvvd, w, p, fl)
            return buf

        compute_compiled.__doc__ = "tau_k [N.m] from ``q`` [rad] at ``t`` [s] (compiled path)."
        return compute_compiled

    def _build_compiled_single(self) -> Callable[[float, np.ndarray], np.ndarray]:
        """One member: the table lookup inlined, no attribute look-up on the hot path."""
        law, tick, w = self.law, self, self.w
        kernel = kernels.compiled("tick")
        p = kernels.parameters(law.u, law.ke, law.kxi, law.kp, law.kd, self.a, self.b, law.lim,
                               np.repeat(law.code, self.n))
        fl = kernels.flags(0, law.friction, law.clip)
        rate, n_table, evaluate = self.rate, self._n_table, self.trajectory.evaluate
        tq, tv, ta, tf = self._rows()
        friction, e = law.friction, self.e
        zeros = np.zeros(self.n)
        rnea, (model, data) = pin.rnea, law._single_model
        ndarray, asarray, f64 = np.ndarray, np.asarray, np.dtype(np.float64)

        def compute_compiled(t: float, q: np.ndarray) -> np.ndarray:
            """tau_k [N.m] from the joint angles ``q`` [rad] at ``t`` [s] (compiled path)."""
            if q.__class__ is not ndarray or q.dtype is not f64:
                q = asarray(q, dtype=float)  # a list or another dtype from the caller
            x = t * rate
            k = int(x + 0.5)
            if k < n_table and abs(x - k) < 1e-6 and k >= 0:
                qd, vd, ad, fvvd = tq[k], tv[k], ta[k], tf[k]
            else:
                qd, vd, ad = evaluate(t)
                fvvd = None
            tick.q_des, tick.qd_des = qd, vd
            if not tick.started:
                np.subtract(qd, q, out=e)
                tick._start()
            tau = rnea(model, data, q, vd, ad)  # checks the size of q
            if fvvd is None:
                fvvd = law.friction_feedforward(vd) if friction else zeros
            kernel(tau, q, qd, fvvd, w, p, fl)
            return tau

        return compute_compiled
