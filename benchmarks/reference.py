"""Bare reference loops: the same closed loop written with plain Pinocchio calls and numpy.

These are the yardsticks of the benchmark: what a hand-written script costs for the same
arithmetic and the same integrator, with no boundtrack object in the loop. Each takes the
paper-family trajectory (:class:`boundtrack.RampedSinusoid`) as its constants and the controller
as plain gain vectors, and returns the state history so the benchmark can check that it computed
the same run as boundtrack.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.integrate import odeint


def ramped_sinusoid_reference(traj):
    """q_d(t), q̇d(t), q̈d(t) of a RampedSinusoid written out joint by joint on floats."""
    joints = list(
        zip(
            traj.offset.tolist(),
            traj.ramp.tolist(),
            traj.amplitude.tolist(),
            traj.omega.tolist(),
            traj.rate.tolist(),
        )
    )

    def reference(t):
        t2 = t * t
        q, qd, qdd = [], [], []
        for c, b, amp, w, a in joints:
            ex = math.exp(-a * (t2 * t))
            s = 1.0 - ex
            s1 = 3.0 * a * t2 * ex
            s2 = (6.0 * a * t - 9.0 * a**2 * (t2 * t2)) * ex
            sn = math.sin(w * t)
            cs = math.cos(w * t)
            g = b + amp * sn
            g1 = amp * w * cs
            g2 = -amp * w**2 * sn
            q.append(g * s + c)
            qd.append(g1 * s + g * s1)
            qdd.append(g2 * s + 2.0 * g1 * s1 + g * s2)
        return np.array(q), np.array(qd), np.array(qdd)

    return reference


def continuous_reference(robot, gains, traj, duration, *, rtol=1e-10, atol=1e-12, rate=1000.0):
    """LSODA (scipy's odeint: ODEPACK's own loop) on [q, q̇, rho] with an arctan Eq. (14)
    written inline; returns (t, y, steps)."""
    model, data = robot.model, robot.data
    fv = robot.friction
    kp, kd, ke, kxi, u = gains.kp, gains.kd, gains.ke, gains.kxi, gains.u
    reference = ramped_sinusoid_reference(traj)
    n = robot.nv

    def rhs(t, y):
        th, v = y[:n], y[n : 2 * n]
        qd, qd_dot, qd_ddot = reference(t)
        e = qd - th
        xi = u * (e - y[2 * n :])
        ff = pin.rnea(model, data, th, qd_dot, qd_ddot) + fv * qd_dot
        tau = ff + (kp * np.arctan(ke * e) + kd * np.arctan(kxi * xi))
        a = pin.aba(model, data, th, v, tau - fv * v)
        return np.concatenate((v, a, xi))

    n_out = int(np.floor(duration * rate + 1e-9)) + 1
    t_out = np.arange(n_out) / rate
    y_out, info = odeint(rhs, np.zeros(3 * n), t_out, tfirst=True, rtol=rtol, atol=atol,
                         full_output=True, mxstep=10_000_000)
    return t_out, y_out, int(info["nst"][-1])


def sampled_reference(robot, gains, traj, duration, *, rate=1000.0, q0=None):
    """1 kHz sampled-data control written as a plain loop: ZOH torque, the exact filter update,
    classical RK4 on Pinocchio's ABA (one step per period); records q, v, e, xi, tau per tick.

    The reference is tabulated on the tick grid first, as a real loop with a known trajectory
    would; no divergence checks. Returns a dict of (N+1, n) arrays.
    """
    model, data = robot.model, robot.data
    world = pin.Convention.WORLD
    fv = robot.friction
    kp, kd, ke, kxi, u = gains.kp, gains.kd, gains.ke, gains.kxi, gains.u
    h = 1.0 / rate
    a_f = np.exp(-u * h)
    b_f = (1.0 - a_f) * u
    n_ticks = int(round(duration * rate))
    t = np.arange(n_ticks + 1) / rate
    tq, tv, ta = traj.evaluate_many(t)
    n = robot.nv
    out = {k: np.empty((n_ticks + 1, n)) for k in ("q", "v", "e", "xi", "tau")}
    q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
    v = np.zeros(n)
    r = np.zeros(n)
    half, sixth = 0.5 * h, h / 6.0
    for k in range(n_ticks + 1):
        e = tq[k] - q
        xi = u * e - r
        tau = (pin.rnea(model, data, q, tv[k], ta[k]) + fv * tv[k]) + (
            kp * np.arctan(ke * e) + kd * np.arctan(kxi * xi)
        )
        r = a_f * r + b_f * e
        out["q"][k], out["v"][k], out["e"][k], out["xi"][k], out["tau"][k] = q, v, e, xi, tau
        if k == n_ticks:
            break
        a1 = pin.aba(model, data, q, v, tau - fv * v, world)
        q2 = q + half * v
        v2 = v + half * a1
        a2 = pin.aba(model, data, q2, v2, tau - fv * v2, world)
        q3 = q + half * v2
        v3 = v + half * a2
        a3 = pin.aba(model, data, q3, v3, tau - fv * v3, world)
        q4 = q + h * v3
        v4 = v + h * a3
        a4 = pin.aba(model, data, q4, v4, tau - fv * v4, world)
        q = q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return out
