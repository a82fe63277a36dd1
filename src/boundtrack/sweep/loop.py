"""Sampled-data closed loop with a plant that differs from the controller's model, and an encoder.

The same loop as :func:`boundtrack.sampled.simulate_sampled` (its
:class:`~boundtrack.sampled.SampledController` computes every tick, its RK4 integrates the plant
between ticks with the torque held), with two differences a robustness study needs:

- the plant is its own :class:`~boundtrack.robot.Robot` (perturbed masses, inertias, friction,
  a payload), while the controller's feedforward uses the model it believes;
- the controller reads the joint angles through an
  :class:`~boundtrack.sweep.perturb.Encoder` (quantized, noisy), not the true ones.

The run records, at every tick t_k = k / rate, the true state, the true tracking error
q_d - q (what the metrics score), the filter output xi and the torque held over the period. With
the nominal plant and an exact encoder it equals ``simulate_sampled`` to the last bit.
"""

from __future__ import annotations

import math

import numpy as np

from .. import __version__
from ..controllers import TrackingController
from ..errors import InputError, SimulationError
from ..robot import Robot
from ..run import Run
from ..sampled import SampledController, _rk4
from ..simulate import _initial
from ..trajectories import Trajectory
from .perturb import Encoder

#: Largest plant integration step [s]: periods longer than this are split into RK4 substeps.
MAX_SUBSTEP = 1e-3


def substeps_for(rate: float, max_substep: float = MAX_SUBSTEP) -> int:
    """RK4 steps per control period 1/rate [s] so that none is longer than ``max_substep``."""
    return max(1, math.ceil(1.0 / (rate * max_substep) - 1e-9))


def simulate_sampled(
    controller: TrackingController,
    plant: Robot,
    trajectory: Trajectory,
    duration: float,
    *,
    rate: float = 1000.0,
    q0: object = None,
    v0: object = None,
    encoder: Encoder | None = None,
    filter_init: str = "zero",
    clip: bool = False,
    max_velocity: float = 1e3,
    metadata: dict[str, object] | None = None,
) -> Run:
    """Simulate ``controller`` driving ``plant`` at ``rate`` [Hz] for ``duration`` [s].

    ``q0``, ``v0`` [rad, rad/s] default to 0. ``clip`` saturates the torque at tau_M. A
    non-finite state or a joint speed above ``max_velocity`` [rad/s] raises
    :class:`SimulationError` carrying the run up to the last good tick.
    """
    believed = controller.robot
    n = plant.nv
    if believed.joint_names != plant.joint_names:
        raise InputError(
            f"the plant's joints {plant.joint_names} differ from the controller's "
            f"{believed.joint_names}"
        )
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    ctrl = SampledController(
        controller, trajectory, rate, filter_init=filter_init, clip=clip, horizon=duration
    )
    n_ticks = max(1, int(round(duration * ctrl.rate)))
    substeps = substeps_for(ctrl.rate)
    dt = ctrl.period / substeps
    q = _initial(q0, n, "q0", "rad")
    v = _initial(v0, n, "v0", "rad/s")
    q_init = q.copy()
    enc = encoder if encoder is not None and not encoder.exact else None
    if enc is not None:
        enc.reset()
    identity = plant.model.nq == n and not plant.has_continuous
    cols = {k: np.empty((n_ticks + 1, n)) for k in ("q", "v", "q_des", "qd_des", "e", "xi", "tau")}
    t_out = np.arange(n_ticks + 1) / ctrl.rate
    failure = ""
    k = 0
    for k in range(n_ticks + 1):
        tau = ctrl.compute(float(t_out[k]), q if enc is None else enc(q))
        cols["q"][k], cols["v"][k], cols["tau"][k] = q, v, tau
        cols["q_des"][k], cols["qd_des"][k] = ctrl.q_des, ctrl.qd_des
        cols["e"][k] = ctrl.q_des - q if identity else plant.difference(q, ctrl.q_des)
        cols["xi"][k] = ctrl.xi
        if k == n_ticks:
            break
        q, v = _rk4(plant, q, v, tau, dt, substeps)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            failure = f"the state became non-finite at t = {t_out[k + 1]:.6g} s"
        elif np.max(np.abs(v)) > max_velocity:
            failure = (
                f"the run diverged at t = {t_out[k + 1]:.6g} s: a joint speed reached "
                f"{np.max(np.abs(v)):.3g} rad/s (> {max_velocity:g} rad/s)"
            )
        if failure:
            k += 1
            break
    m = k if failure else n_ticks + 1
    meta: dict[str, object] = {
        "robot": believed.name,
        "robot_source": believed.source,
        "joint_names": believed.joint_names,
        "effort_limit": believed.effort_limit.tolist(),
        "friction": believed.friction.tolist(),
        "plant_friction": plant.friction.tolist(),
        "controller": controller.describe(),
        "trajectory": trajectory.describe(),
        "duration": float(t_out[n_ticks]),
        "q0": q_init.tolist(),
        "filter_init": filter_init,
        "clip": bool(clip),
        "mode": "sampled",
        "rate": ctrl.rate,
        "integrator": {"method": "RK4", "step": dt, "substeps": substeps},
        "encoder": None if enc is None else {"step": enc.step, "noise": enc.noise},
        "boundtrack_version": __version__,
    }
    meta.update(metadata or {})
    run = Run(t=t_out[:m], metadata=meta, **{key: val[:m] for key, val in cols.items()})
    if failure:
        run.success, run.message = False, failure
        raise SimulationError(failure, time=float(t_out[min(k, n_ticks)]), run=run)
    return run
