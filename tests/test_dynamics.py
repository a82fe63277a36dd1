"""The 2-DOF URDF against the paper's printed closed forms, and the RNEA feedforward identity."""

from __future__ import annotations

import numpy as np
import pytest

from boundtrack.model.dynamics import (
    coriolis_matrix,
    feedforward,
    forward_dynamics,
    gravity,
    mass_matrix,
)


def paper_M(q: np.ndarray) -> np.ndarray:
    c2 = np.cos(q[1])
    return np.array([[3.3 + 0.24 * c2, 0.11 + 0.12 * c2], [0.11 + 0.12 * c2, 0.11]])


def paper_C(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    s2 = np.sin(q[1])
    return np.array([[-0.12 * v[1] * s2, -0.12 * (v[0] + v[1]) * s2], [0.12 * v[0] * s2, 0.0]])


def paper_G(q: np.ndarray) -> np.ndarray:
    return np.array([48.02 * np.sin(q[0]) + 1.96 * np.sin(q[0] + q[1]), 1.96 * np.sin(q[0] + q[1])])


def test_limits_and_friction_from_urdf(arm2):
    np.testing.assert_array_equal(arm2.effort_limit, [120.0, 20.0])
    np.testing.assert_array_equal(arm2.friction, [2.5, 0.2])
    assert arm2.joint_names == ["joint1", "joint2"]


def test_printed_closed_forms_at_random_states(arm2, rng):
    for _ in range(500):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 2)
        v = rng.uniform(-10, 10, 2)
        np.testing.assert_allclose(mass_matrix(arm2, q), paper_M(q), rtol=0, atol=1e-9)
        np.testing.assert_allclose(coriolis_matrix(arm2, q, v), paper_C(q, v), rtol=0, atol=1e-9)
        np.testing.assert_allclose(gravity(arm2, q), paper_G(q), rtol=0, atol=1e-9)


def test_feedforward_is_one_rnea_call_plus_friction(arm2, rng):
    """RNEA(q, q̇d, q̈d) + F_v q̇d = M q̈d + C(q, q̇d) q̇d + G + F_v q̇d."""
    for _ in range(200):
        q, qd, qdd = rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2), rng.uniform(-50, 50, 2)
        expected = paper_M(q) @ qdd + paper_C(q, qd) @ qd + paper_G(q) + np.array([2.5, 0.2]) * qd
        np.testing.assert_allclose(feedforward(arm2, q, qd, qdd), expected, rtol=1e-12, atol=1e-9)


def test_forward_dynamics_inverts_eq1(arm2, rng):
    """M a + C v + G + F_v v = tau for the plant's acceleration a."""
    for _ in range(100):
        q, v, tau = rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2), rng.uniform(-100, 100, 2)
        a = forward_dynamics(arm2, q, v, tau)
        lhs = paper_M(q) @ a + paper_C(q, v) @ v + paper_G(q) + np.array([2.5, 0.2]) * v
        np.testing.assert_allclose(lhs, tau, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_coriolis_identities(arm2, seed):
    """C(q, 0) = 0, and Mdot = C + C^T (Eq. (3)) by central finite differences."""
    rng = np.random.default_rng(seed)
    q, v = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2)
    np.testing.assert_array_equal(coriolis_matrix(arm2, q, np.zeros(2)), np.zeros((2, 2)))
    h = 1e-6
    mdot = (mass_matrix(arm2, q + h * v) - mass_matrix(arm2, q - h * v)) / (2 * h)
    C = coriolis_matrix(arm2, q, v)
    np.testing.assert_allclose(mdot, C + C.T, atol=1e-8)
