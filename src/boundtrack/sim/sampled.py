"""Sampled-data control: Eq. (14) computed at a fixed rate, torque held between samples.

A real controller runs at a fixed period h = 1/rate (1 kHz, say): it reads the joint angles at
t_k = k h, computes a torque and holds it until t_k+1 (zero-order hold). :class:`SampledController`
is that controller, stateful and independent of the simulator: ``reset()`` then one
``compute(t_k, q_k) -> tau_k`` per tick, as a robot's control loop would call it. It is the
one-member case of :class:`boundtrack.sim.tick.Tick`, whose docstring gives the arithmetic.
:func:`simulate_sampled` closes the loop on the model with :class:`boundtrack.sim.plant.Plant`
(optionally a plant other than the controller's model, read through a measurement of q).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._checks import check_duration, check_rate, check_substeps, initial_vector
from .._version import __version__
from ..control.law import TrackingController, check_controller
from ..control.trajectories import Trajectory, check_dof
from ..errors import InputError, SimulationError
from ..model.robot import Robot
from .budget import check_max_velocity, check_samples, diverged
from .measure import read
from .plant import Plant, check_dry_friction
from .run import Run, filter_init_metadata, setting_metadata, user_metadata
from .tick import Law, Tick


class SampledController:
    """Eq. (14) at a fixed rate with the filter discretized exactly (:class:`Tick`, B = 1).

    Parameters
    ----------
    controller:
        The continuous-time law (gains, saturation, robot); a subclass's own law is honoured.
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
        check_dof(trajectory, controller.robot)
        self.controller, self.trajectory, self.robot = controller, trajectory, controller.robot
        self.filter_init, self.clip = filter_init, bool(clip)
        self.law = Law([controller], clip=clip)
        self.tick = Tick(self.law, trajectory, rate, filter_init=filter_init, horizon=horizon)
        self.rate, self.period, self.n = self.tick.rate, self.tick.period, controller.robot.nv
        #: compute(t [s], q [rad]) -> tau [N.m]: the tick's own closure (a new array per call).
        self.compute = self.tick.compute
        self.reset()

    def tabulate(self, horizon: float) -> None:
        """Tabulate q_d and its derivatives on the tick grid up to ``horizon`` [s]."""
        self.tick.tabulate(horizon)
        self.compute = self.tick.compute

    def reset(self) -> None:
        """Forget the filter state: the next :meth:`compute` starts the filter from e(0)."""
        self.tick.reset()

    @property
    def e(self) -> np.ndarray:
        """The last tick's error e_k [rad]."""
        return self.tick.e

    @property
    def xi(self) -> np.ndarray:
        """The last tick's filter output xi_k [rad/s]."""
        return self.tick.xi

    @property
    def r(self) -> np.ndarray:
        """The filter state r for the next tick [rad/s]."""
        return self.tick.r

    @property
    def q_des(self) -> np.ndarray:
        """The last tick's q_d [rad]."""
        return self.tick.q_des

    @property
    def qd_des(self) -> np.ndarray:
        """The last tick's q̇d [rad/s]."""
        return self.tick.qd_des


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
    check_controller(controller, "simulate_sampled")
    metadata = user_metadata(metadata)
    robot = controller.robot
    body = _integrated(robot, plant)
    check_duration(duration)
    substeps = check_substeps(substeps)
    check_rate(rate)
    check_samples(duration, rate, robot.nv)
    max_velocity = check_max_velocity(max_velocity)
    ctrl = SampledController(controller, trajectory, rate, filter_init=filter_init, clip=clip,
                             horizon=duration)
    n_ticks = max(1, int(round(duration * ctrl.rate)))
    q = initial_vector(q0, robot.joint_names, "q0", robot.position_units)
    v = initial_vector(v0, robot.joint_names, "v0", robot.velocity_units)
    check_dry_friction(body, q, ctrl.period, substeps)
    t_out = np.arange(n_ticks + 1) / ctrl.rate
    plant_step = Plant([body], ctrl.period, substeps).step
    cols, m, failure, cause = _loop(ctrl, plant_step, body, t_out, q, v, measure, max_velocity,
                                    progress)
    meta: dict[str, object] = {
        **setting_metadata(controller, trajectory),
        "duration": float(t_out[n_ticks]),
        "q0": q.tolist(),
        "v0": v.tolist(),
        "filter_init": filter_init_metadata(filter_init),
        "clip": bool(clip),
        "mode": "sampled",
        "rate": ctrl.rate,
        "substeps": substeps,
        "integrator": {"method": "RK4", "step": ctrl.period / substeps, "substeps": substeps},
        "boundtrack_version": __version__,
    }
    if plant is not None:
        meta["plant_friction"] = plant.friction.tolist()
    meta.update(metadata)
    run = Run(t=t_out[:m], metadata=meta, **{key: val[:m] for key, val in cols.items()})
    if failure:
        run.success, run.message = False, failure
        raise SimulationError(failure, time=float(t_out[min(m, n_ticks)]), run=run) from cause
    return run


def _integrated(robot: Robot, plant: Robot | None) -> Robot:
    """The robot integrated: ``plant`` if given (it must have the controller's joints), else the
    controller's own."""
    if plant is not None and plant.joint_names != robot.joint_names:
        raise InputError(
            f"the plant's joints {plant.joint_names} differ from the controller's "
            f"{robot.joint_names}"
        )
    return robot if plant is None else plant


def _loop(ctrl: SampledController, plant_step: Callable, body: Robot, t_out: np.ndarray,
          q: np.ndarray, v: np.ndarray, measure: Callable[[np.ndarray], np.ndarray] | None,
          max_velocity: float, progress: Callable[[float], None] | None
          ) -> tuple[dict[str, np.ndarray], int, str, BaseException | None]:
    """Tick and plant step in turn over ``t_out``: (columns, samples kept, failure or "", the
    exception a user's law raised, if one did)."""
    n, n_ticks = body.nv, t_out.size - 1
    cols = {k: np.empty((n_ticks + 1, n)) for k in ("q", "v", "q_des", "qd_des", "e", "xi", "tau")}
    for k in range(n_ticks + 1):
        try:
            tau = ctrl.compute(float(t_out[k]), q if measure is None
                               else read(measure, q, body.joint_names))
        except SimulationError as exc:  # a user's law: a NaN torque, or an error it raised
            if k == 0:
                raise
            return cols, k, f"{exc} at t = {t_out[k]:.6g} s", exc.__cause__
        # the controller acts on the reading; the run keeps the true error
        cols["e"][k] = ctrl.e if measure is None else body.difference(q, ctrl.q_des)
        cols["q"][k], cols["v"][k], cols["tau"][k] = q, v, tau
        cols["q_des"][k], cols["qd_des"][k] = ctrl.q_des, ctrl.qd_des
        cols["xi"][k] = ctrl.xi
        if k == n_ticks:
            break
        q, v = plant_step(q, v, tau)
        failure = ""
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            failure = f"the state became non-finite at t = {t_out[k + 1]:.6g} s"
        elif np.abs(v).max() > max_velocity:
            failure = diverged(float(t_out[k + 1]), v, max_velocity, body)
        if failure:
            return cols, k + 1, failure, None
        if progress is not None and k % 1000 == 0:
            progress(float(t_out[k]))
    return cols, n_ticks + 1, "", None
