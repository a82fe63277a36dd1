"""Gravity's lever over boxes of q (boundtrack.analysis.levers) and the bound it gives the tight
certificate with the modes' sums on a time grid (boxes.moving_bounds): known answers on the
2-DOF arm, and no sampled torque above them on the example arms and random trees."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.analysis import boxes, tight
from boundtrack.analysis.levers import lever_sup
from boundtrack.analysis.tight import feedforward_at, region_box
from boundtrack.experiment.config import load_experiment
from test_tight_bound import FV, G1, G2, P1, P2, P3, random_tree_urdf, tree_trajectory

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def gravity(robot: bt.Robot, q: np.ndarray) -> np.ndarray:
    """G(q) (B, n) by Pinocchio, point by point."""
    data = robot.model.createData()
    return np.array([pin.computeGeneralizedGravity(robot.model, data, x).copy()
                     for x in robot.configuration(q)])


def problem(robot: bt.Robot, traj: bt.Trajectory, duration: float, within_limits: bool
            ) -> boxes.Problem:
    return boxes.Problem(robot, traj, duration, within_limits, False)


def arms(tmp_path: Path) -> list[tuple[bt.Robot, bt.Trajectory, float, bool]]:
    out = []
    for name in ("ur5", "panda"):
        ex = load_experiment(EXAMPLES / f"{name}.toml")
        out.append((ex.robot, ex.trajectory, ex.duration, ex.within_limits))
    for seed, prismatic in ((0, False), (1, True)):
        path = tmp_path / f"tree{seed}.urdf"
        path.write_text(random_tree_urdf(seed, prismatic))
        out.append((bt.load_robot(path), tree_trajectory(), 4.0, False))
    return out


def test_lever_of_the_two_dof_arm_is_the_closed_form(arm2: bt.Robot) -> None:
    """G = [G1 s1 + G2 s12, G2 s12]: over every configuration max|G_1| = G1 + G2 (arm straight
    and level) and max|G_2| = G2."""
    prob = problem(arm2, bt.paper_trajectory(), 10.0, False)
    for i, exact in ((0, G1 + G2), (1, G2)):
        bound, best = lever_sup(prob.levers, i, prob.lo[:2], prob.hi[:2], rtol=1e-6,
                                time_limit=30.0)
        assert exact * (1 - 1e-9) <= bound <= exact * (1 + 2e-6), (i, bound, exact)
        assert best == pytest.approx(exact, rel=1e-6)


def test_lever_box_bounds_hold(tmp_path: Path) -> None:
    """Per random box of the joints below i (the others anywhere), the lever is >= |G_i| at
    points sampled in it; only those joints take a share of its radius."""
    rng = np.random.default_rng(3)
    for robot, traj, duration, within in arms(tmp_path):
        prob = problem(robot, traj, duration, within)
        n = robot.nv
        lo, hi = prob.lo[:n], prob.hi[:n]
        for i in range(n):
            B = 200
            width = (hi - lo) * 10.0 ** rng.uniform(-5, 0, size=(B, n)) / 2
            zc = rng.uniform(lo + width, hi - width)
            parts = np.zeros((B, n))
            up = prob.levers.lever(i, zc, width, parts)
            below = prob.levers.below(i)
            assert np.all(parts[:, np.setdiff1d(np.arange(n), below)] == 0.0)
            assert np.all(parts >= 0.0)
            for b in range(0, B, 4):
                pts = zc[b] + width[b] * rng.uniform(-1, 1, size=(32, n))
                others = np.setdiff1d(np.arange(n), below)
                pts[:, others] = rng.uniform(lo[others], hi[others], size=(32, others.size))
                seen = np.abs(gravity(robot, pts)[:, i]).max()
                assert seen <= up[b] + prob.eps[i], (robot.name, i, seen, up[b])  # rounding


def test_lever_sup_is_sound_and_tight(tmp_path: Path) -> None:
    """max over the region of |G_i| is never above the bound, and the bound is within 2 % of
    the largest |G_i| sampled (10,000 points, raised by a local search): tight where the joints
    above can point the lever along gravity."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(4)
    for robot, traj, duration, within in arms(tmp_path):
        prob = problem(robot, traj, duration, within)
        n = robot.nv
        lo, hi = prob.lo[:n], prob.hi[:n]
        q = rng.uniform(lo, hi, size=(10_000, n))
        G = np.abs(gravity(robot, q))
        for i in range(n):
            bound, best = lever_sup(prob.levers, i, lo, hi, rtol=0.01, time_limit=20.0)
            seen = G[:, i].max()
            start = q[np.argmax(G[:, i])]
            res = minimize(lambda x, r=robot, j=i: -abs(gravity(r, x[None])[0, j]), start,
                           bounds=list(zip(lo, hi)), method="L-BFGS-B")
            seen = max(seen, -res.fun)
            assert seen <= bound + prob.eps[i], (robot.name, i, seen, bound)
            assert best <= bound
            if seen > 1e-9:
                assert bound <= 1.02 * seen, (robot.name, i, seen, bound)


def test_lever_and_rest_tighten_the_panda_shoulder() -> None:
    """On examples/panda.toml (the joint-limit box) the shoulder's torque is mostly gravity:
    the lever plus the rest bound it within 8 % of a torque the arm reaches, where the
    coefficient sums alone are 70 % above it, within a lever budget of 4 s (the shoulder, with
    the fewest coordinates below it, goes first; 3 s bring it to 1.04 times on this machine)."""
    ex = load_experiment(EXAMPLES / "panda.toml")
    prob = problem(ex.robot, ex.trajectory, ex.duration, True)
    bound, grav = tight._lever_rest(prob, 0.02, 4.0)
    best, _, _ = tight._start(prob, False, 4096, 0)
    assert np.all(best <= bound)
    assert bound[1] <= 1.08 * best[1], (bound[1], best[1])
    assert np.isfinite(grav[1]) and grav[1] <= bound[1]  # the shoulder's lever, inside its bound
    coefficients = prob.coefficient_bound(np.array([1]), prob.global_sups[0][None],
                                          prob.global_sups[1][None])[0]
    assert coefficients >= 1.5 * best[1]


def test_moving_bounds_of_the_two_dof_arm_are_the_closed_form(arm2: bt.Robot) -> None:
    """Over every configuration, tau_1 - G_1 = K + A cos q2 + B sin q2 + f_v1 q̇d1 with
    K = P1 q̈d1 + P2 q̈d2, A = P3 (2 q̈d1 + q̈d2), B = -P3 (2 q̇d1 q̇d2 + q̇d2^2) (for joint 2
    K = P2 (q̈d1 + q̈d2), A = P3 q̈d1, B = P3 q̇d1^2). Its modes 0 and +-1 in q2 have the
    moduli |K| and hypot(A, B) / 2 twice, so the combined modes' sums are |K| + hypot(A, B)
    (the sup over q2 of |K + A cos q2 + B sin q2|), + f_v |q̇d|; the bound is their max over t,
    found by the refined grid to 1e-3. The sums of each term's moduli (the triangle over the
    terms) are well above it."""
    traj, duration = bt.paper_trajectory(), 10.0
    prob = problem(arm2, traj, duration, False)
    rest, whole = boxes.moving_bounds(prob)
    t = np.linspace(0.0, duration, 200_001)
    _, v, a = traj.evaluate_many(t)
    v1, v2, a1, a2 = v.T[0], v.T[1], a.T[0], a.T[1]
    exact = np.array([
        np.max(np.abs(P1 * a1 + P2 * a2) + np.hypot(P3 * (2 * a1 + a2), P3 * (2 * v1 * v2 + v2**2))
               + FV[0] * np.abs(v1)),
        np.max(np.abs(P2 * (a1 + a2)) + np.hypot(P3 * a1, P3 * v1**2) + FV[1] * np.abs(v2)),
    ])
    assert np.all(rest >= exact), (rest, exact)
    assert np.all(rest <= exact * (1 + 2e-3)), (rest, exact)
    # the whole torque's: + G1 + G2 and G2 (gravity's modes, of moduli G1/2, G2/2 twice)
    assert whole == pytest.approx(rest + np.array([G1 + G2, G2]), rel=2e-3)
    V, A, _ = prob.global_sups
    triangle = prob.curv.Mabs @ A + prob.curv.Gabs.reshape(2, 4) @ np.outer(V, V).ravel()
    assert np.all(rest < 0.9 * (triangle + prob.fv * V)), (rest, triangle)


def test_moving_bounds_hold(tmp_path: Path) -> None:
    """boxes.moving_bounds (and rest_bound, its first part) >= |tau_i - G_i| and >= |tau_i| at
    20,000 sampled (q, t) of the region and the run, on the UR5, the Panda and two random trees
    (one with prismatic joints)."""
    rng = np.random.default_rng(11)
    for robot, traj, duration, within in arms(tmp_path):
        prob = problem(robot, traj, duration, within)
        n = robot.nv
        lo, hi = region_box(robot, within)
        z = rng.uniform(np.append(lo, 0.0), np.append(hi, duration), size=(20_000, n + 1))
        tau = feedforward_at(robot, traj, z)
        rest, whole = boxes.moving_bounds(prob)
        seen_rest = np.abs(tau - gravity(robot, z[:, :n])).max(axis=0)
        assert np.all(seen_rest <= rest), (robot.name, seen_rest, rest)
        assert np.all(np.abs(tau).max(axis=0) <= whole), (robot.name, whole)
        assert np.array_equal(boxes.rest_bound(prob), rest)
