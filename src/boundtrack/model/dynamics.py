"""Rigid-body terms of Eq. (1) from Pinocchio, with boundtrack's friction.

Eq. (1): M(q) qddot + C(q, qdot) qdot + G(q) + F_v qdot = tau, plus the dry (Coulomb) friction
of the URDF's ``<dynamics friction>`` where an arm has it. Pinocchio's algorithms ignore both the
URDF damping and friction, so boundtrack applies them: :func:`friction_torque` in the simulated
plant and, for F_v (and F_c when the controller compensates it), in the feedforward.

Dry friction is modelled smoothly, F_c tanh(v / v_s) with v_s = ``Robot.coulomb_velocity``
(0.01 rad/s by default): above a few v_s it is F_c sign(v); a joint held by a torque |tau| < F_c
creeps at v_s atanh(tau / F_c) instead of sticking exactly. The fixed-step RK4 plant needs
dt F_c / (v_s m) well below 2.8 for the effective inertia m of the joint (raise ``substeps`` or
v_s for light joints with strong friction). ``q`` is always Pinocchio's configuration (see
:meth:`boundtrack.model.robot.Robot.configuration`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .robot import Robot


def friction_torque(fv: np.ndarray, fc: np.ndarray | None, vs: float, v: np.ndarray
                    ) -> np.ndarray:
    """F_v v + F_c tanh(v / v_s) [N.m or N] (the dry term left out when ``fc`` is None), on
    one row or rows of velocities ``v`` [rad/s or m/s]."""
    if fc is None:
        return fv * v
    return fv * v + fc * np.tanh(v / vs)


def plant_friction(robot: Robot, v: np.ndarray) -> np.ndarray:
    """The friction the simulated plant applies at joint velocities ``v``: viscous and dry."""
    return friction_torque(robot.friction, robot.coulomb if robot.has_coulomb else None,
                           robot.coulomb_velocity, v)


def feedforward_friction(robot: Robot, qd_dot: np.ndarray, coulomb: bool = False) -> np.ndarray:
    """The friction part of the feedforward: F_v q̇d, plus F_c tanh(q̇d / v_s) with
    ``coulomb`` (compensating the arm's dry friction; off in Eq. (14) as printed) [N.m or N]."""
    fc = robot.coulomb if (coulomb and robot.has_coulomb) else None
    return friction_torque(robot.friction, fc, robot.coulomb_velocity, qd_dot)


def feedforward(robot: Robot, q: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray, *,
                coulomb: bool = False) -> np.ndarray:
    """M(q) q̈d + C(q, q̇d) q̇d + G(q) + F_v q̇d [N.m], the model part of Eq. (14).

    One RNEA call at (q, q̇d, q̈d) gives M q̈d + C(q, q̇d) q̇d + G; the friction part
    (:func:`feedforward_friction`) is added.
    """
    rnea = pin.rnea(robot.model, robot.data, q, qd_dot, qd_ddot)
    return rnea + feedforward_friction(robot, qd_dot, coulomb)


def rnea_many(model: pin.Model, q: np.ndarray, v: np.ndarray, a: np.ndarray,
              pool: pin.ModelPool | None = None) -> np.ndarray:
    """RNEA at each row of ``q`` (B, nq), ``v`` and ``a`` (B, nv): one ``rneaInParallel`` call,
    the torques as rows (B, nv). Pinocchio returns a flat (B,) vector when nv = 1 (a 1-DOF arm),
    which would broadcast against (B, 1) rows into a (B, B) table; it is reshaped here."""
    pool = pool if pool is not None else pin.ModelPool(model, 1)
    tau = pin.rneaInParallel(1, pool, np.ascontiguousarray(np.asarray(q, dtype=float).T),
                             np.ascontiguousarray(np.asarray(v, dtype=float).T),
                             np.ascontiguousarray(np.asarray(a, dtype=float).T))
    return np.asarray(tau).reshape(model.nv, -1).T


def feedforward_many(
    robot: Robot, q: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray, *,
    coulomb: bool = False,
) -> np.ndarray:
    """:func:`feedforward` for each row of ``q``, ``qd_dot``, ``qd_ddot``: one batched RNEA call."""
    rnea = rnea_many(robot.model, q, qd_dot, qd_ddot)
    return rnea + feedforward_friction(robot, qd_dot, coulomb)


def mass_matrix(robot: Robot, q: np.ndarray) -> np.ndarray:
    """M(q) [kg.m^2] by CRBA, symmetric."""
    M = pin.crba(robot.model, robot.data, q)
    return np.triu(M) + np.triu(M, 1).T


def coriolis_matrix(robot: Robot, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """C(q, v) [N.m.s/rad], Pinocchio's Coriolis matrix (Mdot - 2C skew-symmetric, Eq. (2))."""
    return np.array(pin.computeCoriolisMatrix(robot.model, robot.data, q, v))


def gravity(robot: Robot, q: np.ndarray) -> np.ndarray:
    """G(q) [N.m]."""
    return np.array(pin.computeGeneralizedGravity(robot.model, robot.data, q))


def forward_dynamics(robot: Robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Joint accelerations [rad/s^2] of Eq. (1): M^-1 (tau - C v - G - friction), by ABA, with
    the plant's friction (:func:`plant_friction`)."""
    return pin.aba(robot.model, robot.data, q, v, tau - plant_friction(robot, v))
