"""Closed-loop runs on the paper's 2-DOF arm against an independent simulation of the paper itself.

The reference below uses nothing of boundtrack: the printed M, C, G (test_dynamics.paper_M, ...)
and F_v of the simulation section, q_d(t) as printed (in degrees) with its derivatives by hand,
the filter of Eqs. (11)-(12) in the paper's own variable r (r' = U xi, xi = U e - r), the law of
Eq. (14) with Sat(x, k) = arctan(k x) (Eq. (38)) or the identity (Eq. (39)), and scipy's DOP853
(an explicit Runge-Kutta method, not the LSODA boundtrack integrates with) at tolerances a
thousand times tighter (the comparison's figures do not move when they are tightened ten times
more; at a hundred times tighter the clipped run's reference was itself off by 2e-9 rad).
Gains, filter poles and initial states are drawn at random, so the comparison holds on settings
beyond the paper's own.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import boundtrack as bt
from boundtrack.sim.continuous import simulate
from test_dynamics import paper_C as coriolis
from test_dynamics import paper_G as gravity
from test_dynamics import paper_M as mass

FV = np.array([2.5, 0.2])  # [N.m.s/rad]
# q_d,i(t) = [A_i (1 - exp(-c_i t^3)) + B_i (1 - exp(-c_i t^3)) sin(w_i t) + D_i] deg
A, B, D = np.array([60.0, 75.0]), np.array([20.0, 105.0]), np.array([5.0, 10.0])
C3, W = np.array([3.0, 2.0]), np.array([6.0, 1.5])


def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_d, q̇d, q̈d [rad, rad/s, rad/s^2] of the printed trajectory, differentiated by hand."""
    g = np.exp(-C3 * t**3)
    s, ds, dds = 1.0 - g, 3 * C3 * t**2 * g, (6 * C3 * t - 9 * C3**2 * t**4) * g
    sin, cos = np.sin(W * t), np.cos(W * t)
    q = A * s + B * s * sin + D
    dq = A * ds + B * (ds * sin + s * W * cos)
    ddq = A * dds + B * (dds * sin + 2 * ds * W * cos - s * W**2 * sin)
    return np.deg2rad(q), np.deg2rad(dq), np.deg2rad(ddq)


def reference(kp, kd, ke, kxi, mu, q0, v0, duration, bounded, clip=None):  # noqa: ANN001, ANN201
    """q(t) on a 1 kHz grid and the RMS of e per joint over [0, duration] (Eq. (41): the
    time integral of e^2, by the trapezoid rule on that grid) [rad], by DOP853 on [q, q̇, r]."""

    def sat(x: np.ndarray, k: np.ndarray) -> np.ndarray:
        return np.arctan(k * x) if bounded else x

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, v, r = y[:2], y[2:4], y[4:]
        qd, vd, ad = desired(t)
        e = qd - q
        xi = mu * e - r  # Eq. (12)
        tau = (mass(q) @ ad + coriolis(q, vd) @ vd + gravity(q) + FV * vd
               + kp * sat(e, ke) + kd * sat(xi, kxi))  # Eq. (14)
        if clip is not None:  # the actuators' limits
            tau = np.clip(tau, -clip, clip)
        acc = np.linalg.solve(mass(q), tau - coriolis(q, v) @ v - gravity(q) - FV * v)
        return np.concatenate((v, acc, mu * xi))  # Eq. (11)

    t = np.arange(int(round(duration * 1000)) + 1) / 1000.0
    y0 = np.concatenate((q0, v0, np.zeros(2)))  # r(0) = 0: xi(0) = U e(0), the paper's start
    sol = solve_ivp(rhs, (0.0, duration), y0, method="DOP853", t_eval=t, rtol=1e-13,
                    atol=1e-14)
    assert sol.success
    e = np.array([desired(tk)[0] for tk in t]) - sol.y[:2].T
    return sol.y[:2].T, np.sqrt(np.trapezoid(e**2, t, axis=0) / duration)


@pytest.mark.parametrize(("seed", "controller", "clip"), [
    (1, "liu_zhu", False), (4, "loria_ortega", True),
    pytest.param(2, "liu_zhu", False, marks=pytest.mark.slow),
    pytest.param(3, "loria_ortega", False, marks=pytest.mark.slow)])
def test_a_run_equals_the_independent_simulation_of_the_printed_model(seed, controller,
                                                                     clip) -> None:
    rng = np.random.default_rng(seed)
    kp, kd = rng.uniform(2.0, 20.0, 2), rng.uniform(0.3, 4.0, 2)
    if clip:  # the linear law's initial torque well past tau_M = (120, 20) N.m
        kp, kd = kp * 50, kd * 5
    ke = kxi = rng.uniform(1.0, 5.0, 2) if controller == "liu_zhu" else np.ones(2)
    mu = rng.uniform(50.0, 500.0, 2)
    q0, v0 = rng.uniform(-0.5, 0.5, 2), rng.uniform(-1.0, 1.0, 2)
    duration = 2.0
    robot = bt.load_robot("direct_drive_2dof")
    gains = bt.Gains.for_robot(robot, kp=kp, kd=kd, ke=ke, kxi=kxi, u=mu)
    ctrl = bt.make_controller(controller, robot, gains)
    run = simulate(ctrl, bt.paper_trajectory(), duration, q0=q0, v0=v0, filter_init="zero",
                   clip=clip)
    q_ref, rms_ref = reference(kp, kd, ke, kxi, mu, q0, v0, duration,
                               bounded=controller == "liu_zhu",
                               clip=np.array([120.0, 20.0]) if clip else None)
    if clip:  # the limits were reached, and held
        assert np.any(np.isclose(np.abs(run.tau), [120.0, 20.0], rtol=0, atol=1e-9))
        assert np.all(np.abs(run.tau) <= [120.0, 20.0])
    # LSODA at its default rtol 1e-10 / atol 1e-12: q within 1.6e-9 rad and the RMS within
    # 5.5e-9 of the reference on these draws; the bounds leave a factor of three or more
    np.testing.assert_allclose(run.q, q_ref, rtol=0, atol=5e-9)
    np.testing.assert_allclose(bt.metrics.rms(run), rms_ref, rtol=2e-8)
