"""Rigid-body terms of Eq. (1) from Pinocchio, with boundtrack's viscous friction.

Eq. (1): M(q) qddot + C(q, qdot) qdot + G(q) + F_v qdot = tau. Pinocchio's algorithms ignore the
URDF damping, so F_v is added here, in the feedforward and in the simulated plant. ``q`` is always
Pinocchio's configuration (see :meth:`boundtrack.model.robot.Robot.configuration`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .robot import Robot


def feedforward(robot: Robot, q: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray) -> np.ndarray:
    """M(q) q̈d + C(q, q̇d) q̇d + G(q) + F_v q̇d [N.m], the model part of Eq. (14).

    One RNEA call at (q, q̇d, q̈d) gives M q̈d + C(q, q̇d) q̇d + G; F_v q̇d is added.
    """
    return pin.rnea(robot.model, robot.data, q, qd_dot, qd_ddot) + robot.friction * qd_dot


def feedforward_many(
    robot: Robot, q: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray
) -> np.ndarray:
    """:func:`feedforward` for each row of ``q``, ``qd_dot``, ``qd_ddot``: one batched RNEA call."""
    pool = pin.ModelPool(robot.model, 1)
    rnea = pin.rneaInParallel(1, pool, q.T, qd_dot.T, qd_ddot.T).T
    return rnea + robot.friction * qd_dot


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
    """Joint accelerations [rad/s^2] of Eq. (1): M^-1 (tau - C v - G - F_v v), by ABA."""
    return pin.aba(robot.model, robot.data, q, v, tau - robot.friction * v)
