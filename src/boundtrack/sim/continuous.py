"""Closed-loop simulation of Eq. (1) under Eq. (14) and the filter of Eqs. (11)-(12).

The state is y = [q, q̇, rho] in joint coordinates ([rad], [rad/s], [rad]) with rho = U^-1 r, the
filter state of Eq. (11) scaled to radians: then xi = U (e - rho) and rho' = xi. The scaling
matters: r ~ U e is 500x larger than the angles, and an absolute tolerance on r would demand e to
1e-3 of the tolerance on q. The filter pole at -mu_i (-500 1/s in the paper) makes the loop mildly
stiff, so continuous time is integrated by LSODA (ODEPACK through scipy; Adams/BDF with automatic
stiffness switching, rtol 1e-10, atol 1e-12 by default), the whole run in one call of ODEPACK's
own loop, which gives the states on a uniform output grid (1 kHz default). A run that may stop
(a non-finite state, a runaway joint speed) is stepped again one step at a time from Python,
which ends it at the first bad step with the data up to there.
"""

from __future__ import annotations

import bisect
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .._checks import check_duration, check_number, check_rate, initial_vector
from .._version import __version__
from ..control.law import TrackingController, check_controller, law_result
from ..control.trajectories import Trajectory, check_dof
from ..errors import SimulationError, TrajectoryError
from ..model.dynamics import plant_friction
from ..registry import Registry
from . import kernels, odepack
from .budget import check_max_velocity, check_samples, diverged
from .run import RUN_ARRAYS, Run, filter_init_metadata, setting_metadata, user_metadata
from .tick import Law, checked_torque, user_law

if TYPE_CHECKING:  # scipy.integrate is imported only for a run stepped from Python
    from scipy.integrate import OdeSolver

#: scipy's integrators by name (``simulate(..., method=...)``): the names of their classes in
#: ``scipy.integrate``, imported by a run stepped from Python (:func:`solver_class`; a usual
#: LSODA run calls ODEPACK's driver alone, :mod:`~boundtrack.sim.odepack`).
METHODS: Registry[str] = Registry(
    "integrator", ((name, name) for name in ("LSODA", "BDF", "Radau", "DOP853", "RK45")),
)


def solver_class(method: str) -> type[OdeSolver]:
    """scipy's integrator class of ``method`` (a name of :data:`METHODS`)."""
    import scipy.integrate

    return getattr(scipy.integrate, METHODS.get(method))


#: Up to this many joints the right-hand side runs the kernel's own source on Python floats: a
#: third of the cost of numpy's calls on arrays this small, and as fast as the compiled kernel on
#: two joints (within ~20 % on six or seven), without numba's import and load (~1 s per process).
#: Larger arms take the compiled kernel where it applies.
SCALAR_MAX_DOF = 12


@dataclass(frozen=True)
class Tolerances:
    """Integrator tolerances (relative, absolute [rad, rad/s]) on the state [q, q̇, rho]."""

    rtol: float = 1e-10
    atol: float = 1e-12

    def __post_init__(self) -> None:
        # a NaN tolerance let LSODA take a few huge steps and return a wrong run; 0 and 0 made
        # ODEPACK fail mid-run
        check_number(self.rtol, "Tolerances rtol", lower=0.0, strict=True)
        check_number(self.atol, "Tolerances atol", "rad, rad/s", lower=0.0)


class ClosedLoop:
    """The right-hand side f(t, y) of the closed loop, plus the signals read from a state.

    The torque is the one :class:`~boundtrack.sim.tick.Law` of every simulator (so a subclass's
    own law and any saturation are honoured). For the library's law and a built-in saturation,
    the operations of :func:`~boundtrack.sim.kernels.rhs_feedback` run in that order on Python
    floats on an arm of up to :data:`SCALAR_MAX_DOF` joints, and compiled on larger arms where
    the Law takes the kernels; both give the same numbers.
    """

    def __init__(
        self, controller: TrackingController, trajectory: Trajectory, clip: bool = False
    ) -> None:
        robot = controller.robot
        check_dof(trajectory, robot)
        self.robot, self.controller, self.trajectory = robot, controller, trajectory
        self.clip, self.n, self.u = clip, robot.nv, controller.filter.u
        self.law = Law([controller], clip=clip)
        # bound once: the right-hand side runs thousands of times per run
        self._model, self._data, self._friction = robot.model, robot.data, robot.friction
        self._identity_chart = robot.identity_chart  # q is theta: no configuration map
        self._kernel = None
        self._floats: list[list[float]] | None = None
        g = controller.gains
        # the kernel's parameter rows: u, ke, kxi, kp, kd, F_v, tau_max
        rows = np.vstack([g.u, g.ke, g.kxi, g.kp, g.kd, robot.friction, robot.effort_limit])
        code = kernels.saturation_code(self.law.saturation)
        plain = (code is not None and self.law.kind == "numpy" and robot.identity_chart
                 and not robot.has_coulomb and self.law.fc is None)
        if plain and robot.nv <= SCALAR_MAX_DOF:
            self._floats = rows.astype(float).tolist()  # the kernel's rows, as lists of floats
            self._flags = kernels.flags(code, True, clip)
            self._desired_at = 0.0  # [s] the time of _desired: q̇d, q̈d, and q_d, q̇d as floats
            self._desired = self._desired_floats(0.0)
        elif plain and self.law.compiled:
            self._kernel = kernels.compiled("rhs")
            self._p = np.ascontiguousarray(rows)
            self._flags = kernels.flags(code, True, clip)

    def signals(self, t: float, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """(q_d, q̇d, e, xi, tau) at state ``y``."""
        n = self.n
        theta, rho = y[:n], y[2 * n :]
        qd, qd_dot, qd_ddot = self.trajectory.evaluate(t)
        e = self.robot.difference(theta, qd)
        xi = self.u * (e - rho)
        tau = self.law.torque(self.robot.configuration(theta), e, xi, qd_dot, qd_ddot)
        return qd, qd_dot, e, xi, tau

    def signals_many(self, t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`signals` at each time of ``t`` (states as rows of ``y``), vectorized."""
        n, robot = self.n, self.robot
        theta, rho = y[:, :n], y[:, 2 * n :]
        qd, qd_dot, qd_ddot = self.trajectory.evaluate_many(t)
        e = robot.difference(theta, qd)
        xi = self.u * (e - rho)
        q = robot.configuration(theta)
        # rows that each carry their own q̇d, q̈d: the law's batched form (a subclass's own,
        # checked like every user law; a non-finite row ends the run, see _first_bad_torque)
        if self.law.kind == "custom":
            tau = user_law(self.controller, "torque_many", q, e, xi, qd_dot, qd_ddot)
            tau = law_result(tau, self.controller, _recording_method(self.controller),
                             (t.size, n))
        else:
            tau = np.asarray(self.controller.torque_many(q, e, xi, qd_dot, qd_ddot), dtype=float)
        if self.clip:
            tau = np.minimum(np.maximum(tau, self.law.neg_lim), self.law.lim)
        return qd, qd_dot, e, xi, tau

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """dy/dt = [q̇, q̈ (Eq. (1) by ABA), rho' = xi] with the torque of :meth:`signals`."""
        n = self.n
        theta, v = y[:n], y[n : 2 * n]
        if self._floats is not None:
            return self._scalar(t, theta, v, y)
        qd, qd_dot, qd_ddot = self.trajectory.evaluate(t)
        if self._kernel is not None:  # the same operations, compiled
            tau = pin.rnea(self._model, self._data, theta, qd_dot, qd_ddot)
            out = np.empty(3 * n)
            self._kernel(tau, y, qd, qd_dot, self._p, out, self._flags)
            out[n : 2 * n] = pin.aba(self._model, self._data, theta, v, tau)
            return out
        if self._identity_chart:
            e, q = qd - theta, theta
        else:
            e, q = self.robot.difference(theta, qd), self.robot.configuration(theta)
        xi = self.u * (e - y[2 * n :])
        tau = self.law.torque(q, e, xi, qd_dot, qd_ddot)
        a = pin.aba(self._model, self._data, q, v, tau - plant_friction(self.robot, v))
        return np.concatenate((v, a, xi))

    def _desired_floats(self, t: float) -> tuple[np.ndarray, np.ndarray, list[float], list[float]]:
        """(q̇d, q̈d, q_d as floats, q̇d as floats) at ``t`` [s]."""
        qd, qd_dot, qd_ddot = self.trajectory.evaluate(t)
        return qd_dot, qd_ddot, qd.tolist(), qd_dot.tolist()

    def _scalar(self, t: float, theta: np.ndarray, v: np.ndarray, y: np.ndarray) -> np.ndarray:
        """dy/dt by :func:`~boundtrack.sim.kernels.rhs_feedback` itself, not compiled, on
        Python floats (the same operations in the same order as the compiled kernel).

        q_d at the last time asked is kept: the integrator asks again at the same t for about
        half the calls (its corrector iterations, its finite-difference Jacobian)."""
        n = self.n
        if t != self._desired_at:
            self._desired, self._desired_at = self._desired_floats(t), t
        qd_dot, qd_ddot, qd_floats, qd_dot_floats = self._desired
        tau = pin.rnea(self._model, self._data, theta, qd_dot, qd_ddot).tolist()
        out = [0.0] * (3 * n)
        kernels.rhs_feedback(tau, y.tolist(), qd_floats, qd_dot_floats, self._floats, out,
                             self._flags)
        out[n : 2 * n] = pin.aba(self._model, self._data, theta, v, np.array(tau)).tolist()
        return np.array(out)


def simulate(
    controller: TrackingController,
    trajectory: Trajectory,
    duration: float,
    *,
    q0: object = None,
    v0: object = None,
    filter_init: str | np.ndarray = "zero",
    clip: bool = False,
    rate: float = 1000.0,
    tolerances: Tolerances = Tolerances(),
    method: str = "LSODA",
    max_velocity: float = 1e3,
    max_steps: int = 10_000_000,
    progress: Callable[[float], None] | None = None,
    metadata: dict[str, object] | None = None,
) -> Run:
    """Simulate the closed loop for ``duration`` [s] from q(0) = ``q0`` [rad], q̇(0) = ``v0``.

    ``rate`` [Hz] is the output sampling rate; the run ends at the last sample of that grid at or
    before ``duration``, which its metadata records (as a sampled run records its whole number
    of periods). ``clip`` saturates the applied torque at the robot's effort limits (off by
    default, as in the paper). A state that becomes non-finite or a joint speed above
    ``max_velocity`` [rad/s] stops the run with :class:`SimulationError`, whose ``run``
    attribute holds the samples up to the last good step.
    """
    check_controller(controller, "simulate")
    metadata = user_metadata(metadata)
    check_duration(duration)
    check_rate(rate, "output")
    check_samples(duration, rate, controller.robot.nv, what="output")
    max_steps = _check_limits(max_velocity, max_steps)
    METHODS.get(method)  # an unknown name is refused before the run
    loop = ClosedLoop(controller, trajectory, clip)
    theta0, vel0, y0 = _initial_state(loop, q0, v0, filter_init)
    n_out = int(np.floor(duration * rate + 1e-9)) + 1
    t_out = np.arange(n_out) / rate
    end = float(t_out[-1])  # [s] the run's last sample: the whole-run and stepped paths stop there
    progress = _forward_only(progress)  # a run stepped again after its whole-run try
    whole = None
    if method == "LSODA":  # the usual run: LSODA driven from its own loop (no failure, or None)
        whole = _integrate_whole(loop, t_out, y0, tolerances, max_velocity, max_steps, progress)
    if whole is not None:
        y_out, steps, failure, cause = whole[0], whole[1], "", None
        k = t_out.size
    else:  # any other method, or a run that stops: one step at a time, checked after each
        solver = solver_class(method)(loop, 0.0, y0, end, rtol=tolerances.rtol,
                                      atol=tolerances.atol)
        y_out, k, steps, failure, cause = _integrate(solver, loop, t_out, y0, max_velocity,
                                                     max_steps, progress)
        fail_time = float(solver.t)
    run, recorded, raised = _collect(loop, t_out[:k], y_out[:k], metadata, end, clip,
                                     filter_init, tolerances, method, theta0, vel0)
    cut, bad = _first_bad_torque(loop, run)
    if raised is not None and cut == run.t.size:  # the law raised at sample `recorded`
        bad = f"{raised} at t = {t_out[recorded]:.6g} s"
    if bad:  # a user's law, fine where the integrator asked, not at a recorded sample
        run = _head(run, cut)
        if not failure:  # else the integration's own failure, which came first, says why
            failure, fail_time = bad, float(t_out[cut])
            cause = raised.__cause__ if raised is not None and cut == recorded else None
    if failure:
        run.success, run.message = False, failure
        # no sample to keep (the law failed at t = 0): no run, as a sampled run's first tick
        raise SimulationError(failure, time=fail_time,
                              run=run if run.t.size else None) from cause
    run.metadata["integrator_steps"] = steps
    return run


def _initial_state(loop: ClosedLoop, q0: object, v0: object, filter_init: str | np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q(0) [rad or m], q̇(0), y(0) = [q, q̇, rho]) from the user's q0, v0 and filter start,
    checked; a trajectory not finite at t = 0 is refused."""
    robot, controller = loop.robot, loop.controller
    theta0 = initial_vector(q0, robot.joint_names, "q0", robot.position_units)
    vel0 = initial_vector(v0, robot.joint_names, "v0", robot.velocity_units)
    start = loop.trajectory.evaluate(0.0)
    if not all(np.isfinite(x).all() for x in start):
        raise TrajectoryError(
            "the desired trajectory q_d, its velocity or acceleration is not finite at t = 0 s"
        )
    r0 = controller.filter.initial_state(robot.difference(theta0, start[0]), filter_init)
    return theta0, vel0, np.concatenate((theta0, vel0, r0 / controller.filter.u))


def _check_limits(max_velocity: float, max_steps: int) -> int:
    """``max_velocity`` > 0 [rad/s] (inf: no speed limit) and ``max_steps`` a whole number >= 1,
    returned as an int: a NaN speed limit used to switch the divergence check off without a
    word, and 0 steps failed at the first one."""
    check_max_velocity(max_velocity)
    return int(check_number(max_steps, "max_steps", lower=1.0, integer=True))


def _forward_only(progress: Callable[[float], None] | None) -> Callable[[float], None] | None:
    """``progress`` called only with times past every time it was given: a run that is stepped
    again from t = 0 after its whole-run try stopped does not move a progress bar back."""
    if progress is None:
        return None
    reached = [-math.inf]

    def forward(t: float) -> None:
        if t > reached[0]:
            reached[0] = t
            progress(t)

    return forward


def _first_bad_torque(loop: ClosedLoop, run: Run) -> tuple[int, str]:
    """The first sample whose recorded torque (a user's law at that state) is not finite, and
    the law's error for it at its time; (number of samples, "") when every one is finite."""
    finite = np.isfinite(run.tau).all(axis=1)
    if loop.law.kind != "custom" or finite.all():
        return run.t.size, ""
    k = int(np.argmin(finite))
    try:
        checked_torque(run.tau[k], loop.controller, _recording_method(loop.controller), (loop.n,),
                       loop.robot.configuration(run.q[k]))
    except SimulationError as exc:
        return k, f"{exc} at t = {run.t[k]:.6g} s"
    return k, f"the recorded torque is not finite at t = {run.t[k]:.6g} s"  # pragma: no cover


def _recording_method(controller: TrackingController) -> str:
    """The method of a user's law that computes the recorded torques, for its messages."""
    return "torque" if controller.torque_row_by_row else "torque_many"


def _head(run: Run, k: int) -> Run:
    """The first ``k`` samples of ``run`` (same metadata)."""
    return Run(**{key: getattr(run, key)[:k] for key in RUN_ARRAYS}, metadata=run.metadata)


def _failure(solver: OdeSolver, y: np.ndarray, msg: object, loop: ClosedLoop, steps: int,
             max_velocity: float, max_steps: int) -> str:
    """Why the run must stop after this integrator step ("" to go on)."""
    n, t = loop.n, solver.t
    if solver.status == "failed":
        return f"the integrator failed at t = {t:.6g} s: {msg}"
    if not np.isfinite(y).all():
        out = f"the state became non-finite at t = {t:.6g} s"
        if not all(np.isfinite(x).all() for x in loop.trajectory.evaluate(t)):
            out += " (the desired trajectory is not finite there)"
        return out
    if float(np.abs(y[n : 2 * n]).max()) > max_velocity:
        return diverged(t, y[n : 2 * n], max_velocity, loop.robot)
    if steps >= max_steps:
        return (f"more than {max_steps} integrator steps before t = {t:.6g} s: the loop is too "
                "stiff to integrate (gains, filter rate U or friction far above the arm's scale?"
                " check them, or simulate sampled, mode = \"sampled\", at the control rate)")
    return ""


class _Stop(Exception):
    """Raised by the right-hand side of :func:`_integrate_whole` at a state that may end the
    run: the run is then stepped again one step at a time, which says where and why."""


def _integrate_whole(loop: ClosedLoop, t_out: np.ndarray, y0: np.ndarray, tol: Tolerances,
                     max_velocity: float, max_steps: int,
                     progress: Callable[[float], None] | None) -> tuple[np.ndarray, int] | None:
    """LSODA from t = 0 to the end with the states at ``t_out``, stepped by ODEPACK itself
    (:func:`~boundtrack.sim.odepack.odeint`, what scipy's ``odeint`` calls): the same method
    and tolerances as the ``LSODA`` class stepped from Python, without the ~30 us of Python per
    step (a 10 s run of the paper's arm takes ~4000 steps). (states, integrator steps), or None
    where the run may stop (a non-finite state, a joint speed above ``max_velocity``, more than
    ``max_steps`` steps, or ODEPACK's own failure; any state the integrator tries counts, even
    in a step it rejects): :func:`_integrate` then steps it again and ends it where it must."""
    n, duration = loop.n, float(t_out[-1])
    every = duration / 200.0  # [s] between progress reports
    seen = {"t": 0.0}

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        ys = y.tolist()
        if not (max(map(abs, ys[n : 2 * n])) <= max_velocity and math.isfinite(sum(ys))):
            raise _Stop
        if progress is not None and t >= seen["t"] + every:
            seen["t"] = t
            progress(min(t, duration))
        return loop(t, y)

    with warnings.catch_warnings():  # a failing run is stepped again, which says why
        warnings.simplefilter("ignore")
        try:
            y, info, reached = odepack.odeint(rhs, y0, t_out, rtol=tol.rtol, atol=tol.atol,
                                              mxstep=max_steps)
        except (_Stop, SimulationError):  # SimulationError: a user's law gave a NaN torque
            return None
    steps = int(info["nst"][-1])
    if not reached or steps >= max_steps or not (
            np.isfinite(y).all() and np.abs(y[:, n : 2 * n]).max() <= max_velocity):
        return None
    if progress is not None:
        progress(duration)
    return y, steps


def _integrate(solver: OdeSolver, loop: ClosedLoop, t_out: np.ndarray, y0: np.ndarray,
               max_velocity: float, max_steps: int,
               progress: Callable[[float], None] | None
               ) -> tuple[np.ndarray, int, int, str, BaseException | None]:
    """Step ``solver`` to the end (or a failure), reading the states at ``t_out`` from its dense
    output: (states, samples filled, integrator steps, failure message or "", the exception a
    user's law raised, if one did). scipy's own warning of a failing step (LSODA's "Repeated
    convergence failures ...") is the failure's reason, not two lines on stderr."""
    y_out = np.empty((t_out.size, y0.size))
    y_out[0] = y0
    k, steps, failure, cause = 1, 0, "", None
    n = loop.n
    grid = t_out.tolist()  # bisect on floats: the step's own work is a few microseconds
    with warnings.catch_warnings():
        warnings.filterwarnings("error", category=UserWarning, module=r"scipy\.integrate")
        while solver.status == "running":
            try:
                msg = solver.step()
            except SimulationError as exc:  # a user's law: a NaN torque, or an error it raised
                failure = f"{exc}, in the integrator step after t = {solver.t:.6g} s"
                cause = exc.__cause__
                break
            except UserWarning as exc:  # the integrator's own, as it fails
                failure = f"the integrator failed at t = {solver.t:.6g} s: {exc}"
                break
            steps += 1
            ys = solver.y.tolist()
            # the usual step at a glance (a nan or inf anywhere makes the sum so); any other is
            # looked at by _failure, which also says what is wrong
            if not (max(map(abs, ys[n : 2 * n])) <= max_velocity and math.isfinite(sum(ys))
                    and steps < max_steps and solver.status != "failed"):
                failure = _failure(solver, solver.y, msg, loop, steps, max_velocity, max_steps)
                if failure:
                    break
            j = bisect.bisect_right(grid, solver.t)
            if j > k:
                y_out[k:j] = solver.dense_output()(t_out[k:j]).T
                k = j
            if progress is not None:
                progress(solver.t)
    return y_out, k, steps, failure, cause


def _collect(
    loop: ClosedLoop,
    t: np.ndarray,
    y: np.ndarray,
    metadata: dict[str, object] | None,
    duration: float,
    clip: bool,
    filter_init: object,
    tol: Tolerances,
    method: str,
    q0: np.ndarray,
    v0: np.ndarray,
) -> tuple[Run, int, SimulationError | None]:
    """The run of the states ``y`` at times ``t``, with its recorded signals; a user's law that
    raises at one of them keeps the samples before it: (run, samples kept, the law's error or
    None)."""
    n = loop.n
    cols, kept, raised = _recorded_signals(loop, t, y)
    t, y = t[:kept], y[:kept]
    meta: dict[str, object] = {
        **setting_metadata(loop.controller, loop.trajectory),
        "duration": duration,
        "q0": q0.tolist(),
        "v0": v0.tolist(),
        "filter_init": filter_init_metadata(filter_init),
        "clip": clip,
        "mode": "continuous",
        "integrator": {"method": method, "rtol": tol.rtol, "atol": tol.atol},
        "boundtrack_version": __version__,
    }
    meta.update(metadata)
    return Run(
        t=t,
        q=y[:, :n],
        v=y[:, n : 2 * n],
        q_des=cols[0],
        qd_des=cols[1],
        e=cols[2],
        xi=cols[3],
        tau=cols[4],
        metadata=meta,
    ), kept, raised


def _recorded_signals(loop: ClosedLoop, t: np.ndarray, y: np.ndarray
                      ) -> tuple[tuple[np.ndarray, ...], int, SimulationError | None]:
    """:meth:`ClosedLoop.signals_many` at the samples; where a user's law raises on them (it
    may, at a state the integrator never asked about), the samples one at a time up to the
    first it raises at: (signals, samples kept, the law's error or None)."""
    try:
        return loop.signals_many(t, y), t.size, None
    except SimulationError as exc:
        if loop.law.kind != "custom":
            raise
        first = exc
    rows: list[tuple[np.ndarray, ...]] = []
    for j in range(t.size):
        try:
            rows.append(loop.signals_many(t[j : j + 1], y[j : j + 1]))
        except SimulationError as exc:
            first = exc
            break
    else:  # every sample alone is fine: the law failed on them together
        j, first = t.size, None
    n = loop.n
    cols = tuple(np.concatenate([r[i] for r in rows]) if rows else np.empty((0, n))
                 for i in range(5))
    return cols, j, first
