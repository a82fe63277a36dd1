"""The partial sums' bound of one joint's torque (boundtrack.analysis.partial): with every
coordinate kept exact it is the torque's own maximum (the 2-DOF arm's printed closed forms), and
no sampled torque is above it on the Panda's joint-limit box and a random tree."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.analysis import partial
from boundtrack.analysis.boxes import Problem
from boundtrack.analysis.tight import feedforward_at, region_box
from boundtrack.experiment.config import load_experiment
from test_tight_bound import printed_maxima, random_tree_urdf, tree_trajectory

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_two_dof_partial_bound_is_the_printed_maximum(arm2: bt.Robot) -> None:
    """On the 2-DOF arm both angles are kept and (share 0) no mode is left out, so no mode is
    summed by its modulus: F is |tau_i| itself and the bound closes on max |tau_i| over q and
    t, within rtol (and never below)."""
    traj, duration = bt.paper_trajectory(), 10.0
    prob = Problem(arm2, traj, duration, False, False)
    exact = printed_maxima(traj, duration)
    for i in range(2):
        bound, found = partial.partial_bound(prob, i, 0.0, rtol=1e-3, time_limit=20.0,
                                             t_peak=1.3, share=0.0)
        assert exact[i] * (1 - 1e-9) <= bound <= exact[i] * (1 + 2e-3), (i, bound, exact[i])
        assert found == pytest.approx(exact[i], rel=2e-3)


def test_two_dof_rest_bound_is_the_printed_maximum_without_gravity(arm2: bt.Robot) -> None:
    """Without gravity's column the partial sums bound |tau_i - G_i| = |M_i q̈d + C_i q̇d +
    f_vi q̇di|: on the 2-DOF arm, every angle kept and no mode left out, the bound closes on its
    maximum from the printed forms (far below that of |tau_i|: gravity is most of joint 1's
    torque)."""
    traj, duration = bt.paper_trajectory(), 10.0
    prob = Problem(arm2, traj, duration, False, False)
    exact = printed_maxima(traj, duration, gravity=False)
    assert exact[0] < 0.7 * printed_maxima(traj, duration)[0]
    for i in range(2):
        bound, found = partial.partial_bound(prob, i, 0.0, rtol=1e-3, time_limit=20.0,
                                             t_peak=1.3, share=0.0, gravity=False)
        assert exact[i] * (1 - 1e-9) <= bound <= exact[i] * (1 + 2e-3), (i, bound, exact[i])
        assert found == pytest.approx(exact[i], rel=2e-3)


def _sampled(robot: bt.Robot, traj: bt.Trajectory, duration: float, within: bool, i: int,
             seed: int) -> float:
    rng = np.random.default_rng(seed)
    n = robot.nv
    lo, hi = region_box(robot, within)
    z = rng.uniform(np.append(lo, 0.0), np.append(hi, duration), size=(20_000, n + 1))
    return float(np.abs(feedforward_at(robot, traj, z)[:, i]).max())


def test_partial_bound_holds_on_the_panda_first_joint() -> None:
    """examples/panda.toml, joint 1 (no gravity; the limits bind joints 2, 4, 6): the bound
    after a few seconds is above every sampled torque, and below the sum of every mode's
    modulus (which takes every phase as free)."""
    ex = load_experiment(EXAMPLES / "panda.toml")
    prob = Problem(ex.robot, ex.trajectory, ex.duration, True, False)
    seen = _sampled(ex.robot, ex.trajectory, ex.duration, True, 0, 1)
    bound, found = partial.partial_bound(prob, 0, seen, rtol=0.02, time_limit=4.0,
                                         t_peak=0.537)
    assert seen <= found <= bound
    from boundtrack.analysis.boxes import moving_bounds
    assert bound < moving_bounds(prob)[1][0]


@pytest.mark.slow  # ~10 s: the Panda's spectrum, local searches, lever and partial sums
def test_rest_bound_and_lever_hold_on_the_panda_hand_joint() -> None:
    """examples/panda.toml, joint 7 (mostly gravity; the joint-limit box): after a few seconds
    the partial sums of tau_7 - G_7 are above every sampled |tau_7 - G_7| (uniform samples and
    the best points of local searches), and with gravity's lever added, above every sampled
    |tau_7|, the largest the arm reaches (0.0411 N.m) included; the two together are well below
    the sums of the modes' moduli the lever was added to before."""
    from boundtrack.analysis import tight
    from boundtrack.analysis.levers import lever_sup
    from boundtrack.model.dynamics import gravity

    ex = load_experiment(EXAMPLES / "panda.toml")
    robot, traj, duration = ex.robot, ex.trajectory, ex.duration
    prob = Problem(robot, traj, duration, True, False)
    n, i = robot.nv, 6
    rng = np.random.default_rng(3)
    lo, hi = region_box(robot, True)
    z = rng.uniform(np.append(lo, 0.0), np.append(hi, duration), size=(20_000, n + 1))
    best, where, _ = tight._start(prob, False, 4096, 0, starts=2)
    z = np.vstack((z, where))  # (joint coordinates, time) per joint
    tau = feedforward_at(robot, traj, z)[:, i]
    rest = tau - np.array([gravity(robot, q)[i] for q in z[:, :n]])
    assert np.abs(tau).max() == pytest.approx(0.0411, rel=0.01)
    lever, _ = lever_sup(prob.levers, i, prob.lo[:n], prob.hi[:n], rtol=0.002, time_limit=2.0)
    bound, _ = partial.partial_bound(prob, i, 0.0, rtol=0.02, time_limit=4.0, t_peak=0.541,
                                     gravity=False)
    assert np.abs(rest).max() <= bound
    assert np.abs(tau).max() <= lever + bound
    outer, grav = tight._lever_rest(prob, 0.02, 2.0)
    assert lever + bound < 0.9 * outer[i] and grav[i] >= lever * (1 - 1e-3)


@pytest.mark.parametrize("seed, prismatic", [(0, False), (1, True)])
def test_partial_bound_holds_on_a_random_tree(tmp_path: Path, seed: int, prismatic: bool
                                              ) -> None:
    """A random tree (with prismatic joints in one): per joint whose torque depends on two
    revolute coordinates or more, a short search's bound is above every sampled torque."""
    path = tmp_path / "tree.urdf"
    path.write_text(random_tree_urdf(seed, prismatic))
    robot, traj, duration = bt.load_robot(path), tree_trajectory(), 4.0
    prob = Problem(robot, traj, duration, False, False)
    ran = 0
    for i in range(robot.nv):
        bound, _ = partial.partial_bound(prob, i, 0.0, rtol=0.02, time_limit=1.0, t_peak=1.0)
        if np.isfinite(bound):
            ran += 1
            assert _sampled(robot, traj, duration, False, i, seed) <= bound, i
    assert ran >= 1


def test_partial_bound_gives_up_below_what_it_samples(arm2: bt.Robot) -> None:
    """Given a bound already held (``ceiling``) that F at the points it tries reaches, the
    search cannot do better: it is not run (inf), and it is run for a ceiling above them."""
    prob = Problem(arm2, bt.paper_trajectory(), 10.0, False, False)
    assert partial.partial_bound(prob, 0, 0.0, rtol=0.02, time_limit=5.0, t_peak=1.3,
                                 ceiling=1.0) == (np.inf, 0.0)
    bound, _ = partial.partial_bound(prob, 0, 0.0, rtol=0.02, time_limit=5.0, t_peak=1.3,
                                     ceiling=1e3)
    assert np.isfinite(bound)
