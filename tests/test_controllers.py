"""Eq. (14) and its named instances: torques by hand, the strict bound, gain validation."""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.model.dynamics import feedforward

KP, KD, KE = np.array([4.5, 4.0]), np.array([1.5, 0.5]), np.array([3.0, 2.0])
#: The named instances of Eq. (14) (the baselines have their own laws: tests/test_baselines.py).
EQ14 = sorted(n for n, s in bt.CONTROLLERS.items() if s.controller_class is None)


def _hand(name, e, xi, ff):
    if name == "liu_zhu":
        return ff + KP * np.arctan(KE * e) + KD * np.arctan(KE * xi)
    if name == "msc":
        return ff + KP * np.arctan(e) + KD * np.arctan(xi)
    if name == "loria_ortega":
        return ff + KP * e + KD * xi
    if name == "loria_nijmeijer":
        return ff + KP * np.tanh(e) + KD * np.tanh(xi)
    if name == "moreno_valenzuela":
        return ff + KP * np.tanh(KE * e) + KD * np.tanh(KE * xi)
    raise AssertionError(name)


def _gains(arm2, name):
    if bt.CONTROLLERS[name].fixed_error_gain:
        return bt.Gains.for_robot(arm2, kp=KP, kd=KD, u=500)
    return bt.Gains.for_robot(arm2, kp=KP, kd=KD, ke=KE, kxi=KE, u=500)


@pytest.mark.parametrize("name", EQ14)
def test_torque_against_hand_computation(arm2, rng, name):
    ctrl = bt.make_controller(name, arm2, _gains(arm2, name))
    for _ in range(50):
        q, qd, qdd = rng.uniform(-3, 3, 2), rng.uniform(-3, 3, 2), rng.uniform(-20, 20, 2)
        e, xi = rng.normal(0, 0.5, 2), rng.normal(0, 5, 2)
        ff = feedforward(arm2, q, qd, qdd)
        np.testing.assert_allclose(
            ctrl.torque(q, e, xi, qd, qdd), _hand(name, e, xi, ff), rtol=1e-13, atol=1e-12
        )


@pytest.mark.parametrize("name", [n for n in EQ14 if n != "loria_ortega"])
def test_strict_bound_with_huge_errors(arm2, rng, name):
    """|tau_i| <= |feedforward_i + F_v q̇d_i| + (k_pi + k_di) p for any e, xi (Eq. (15))."""
    ctrl = bt.make_controller(name, arm2, _gains(arm2, name))
    p = ctrl.saturation.p
    for _ in range(2000):
        q, qd, qdd = rng.uniform(-7, 7, 2), rng.uniform(-10, 10, 2), rng.uniform(-100, 100, 2)
        scale = 10.0 ** rng.uniform(-3, 9)
        e, xi = rng.normal(0, scale, 2), rng.normal(0, scale * 500, 2)
        tau = ctrl.torque(q, e, xi, qd, qdd)
        bound = np.abs(feedforward(arm2, q, qd, qdd)) + (KP + KD) * p
        assert np.all(np.abs(tau) <= bound * (1 + 1e-12))
    np.testing.assert_allclose(ctrl.feedback_bound, (KP + KD) * p)


def test_unsaturated_controller_has_no_bound(arm2):
    ctrl = bt.make_controller("loria_ortega", arm2, _gains(arm2, "loria_ortega"))
    assert np.all(np.isinf(ctrl.feedback_bound))


@pytest.mark.parametrize(
    "kwargs,gain,joint",
    [
        (dict(kp=[4.5, 0.0], kd=1), "kp", "joint2"),
        (dict(kp=[4.5, 4], kd=[-1, 1]), "kd", "joint1"),
        (dict(kp=1, kd=1, ke=[3, 0.5]), "ke", "joint2"),
        (dict(kp=1, kd=1, kxi=[0.9, 2]), "kxi", "joint1"),
        (dict(kp=[1, np.nan], kd=1), "kp", "joint2"),
        (dict(kp=1, kd=1, u=[500, np.inf]), "u", "joint2"),
    ],
)
def test_bad_gains_name_gain_and_joint(arm2, kwargs, gain, joint):
    with pytest.raises(bt.GainError) as err:
        bt.Gains.for_robot(arm2, **kwargs)
    assert err.value.gain == gain and err.value.joint == joint
    assert joint in str(err.value)


def test_wrong_length_and_unknown_joint(arm2):
    with pytest.raises(bt.GainError, match="3 values but the robot has 2 joints"):
        bt.Gains.for_robot(arm2, kp=[1, 2, 3], kd=1)
    with pytest.raises(bt.GainError, match="unknown joint"):
        bt.Gains.for_robot(arm2, kp={"joint1": 1, "elbow": 2}, kd=1)


def test_fixed_error_gain_instances_reject_other_gains(arm2):
    g = bt.Gains.for_robot(arm2, kp=KP, kd=KD, ke=KE, kxi=KE)
    with pytest.raises(bt.GainError, match="msc .* fixes"):
        bt.make_controller("msc", arm2, g)
    with pytest.raises(bt.UnknownNameError, match="liu_zhu"):
        bt.make_controller("pid", arm2, g)


def test_torque_many_equals_row_by_row(arm2, paper_gains, rng):
    """The batched torque used to record runs is the torque applied, row by row."""
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    q, qd, qdd = rng.uniform(-3, 3, (50, 2)), rng.uniform(-3, 3, (50, 2)), rng.normal(0, 9, (50, 2))
    e, xi = rng.normal(0, 0.5, (50, 2)), rng.normal(0, 5, (50, 2))
    rows = np.array([ctrl.torque(*a) for a in zip(q, e, xi, qd, qdd)])
    np.testing.assert_allclose(ctrl.torque_many(q, e, xi, qd, qdd), rows, rtol=1e-13, atol=1e-12)


def test_gains_built_directly_are_checked_by_the_controller(arm2):
    """``bt.Gains(...)`` skips ``Gains.for_robot``'s checks; a controller given it checks it the
    same way (a wrong length, a negative K_p, K_e < 1 refused naming the gain and the joint;
    a scalar U broadcast), so a run of such gains torques like the validated ones."""
    def direct(**change):
        return bt.Gains(**({"kp": KP, "kd": KD, "ke": KE, "kxi": KE, "u": 500.0} | change))

    for change, words in (({"kp": [4.5]}, ("gain kp", "has 1 values", "2 joints")),
                          ({"kp": np.array([4.5, -4.0])}, ("gain kp", "'joint2'", "> 0")),
                          ({"ke": np.array([0.5, 2.0])}, ("gain ke", "'joint1'", ">= 1")),
                          ({"u": float("nan")}, ("gain u", "'joint1'"))):
        with pytest.raises(bt.GainError) as err:
            bt.make_controller("liu_zhu", arm2, direct(**change))
        assert all(w in str(err.value) for w in words), (change, str(err.value))
    ctrl = bt.make_controller("liu_zhu", arm2, direct())
    assert ctrl.gains.u.tolist() == [500.0, 500.0]
    with pytest.raises(bt.GainError, match="gain kd .*'joint1'.* > 0"):
        ctrl.replaced(gains=direct(kd=np.zeros(2)))
    checked = bt.make_controller("liu_zhu", arm2, bt.Gains.for_robot(arm2, kp=KP, kd=KD, ke=KE,
                                                                      kxi=KE, u=500))
    q, e, xi, v, a = (np.array([0.3, -0.2]), np.array([0.1, -0.4]), np.array([2.0, 1.0]),
                      np.array([0.5, 1.0]), np.array([-1.0, 3.0]))
    assert np.array_equal(ctrl.torque(q, e, xi, v, a), checked.torque(q, e, xi, v, a))


@pytest.mark.parametrize("entry", ["certify", "design_gains", "simulate", "simulate_sampled",
                                   "simulate_batch"])
def test_public_entry_points_given_a_robot_say_what_they_take(arm2, entry):
    """A robot (or a controller's name) where a controller is expected: an InputError naming
    the function and how to make a controller, not an AttributeError from inside."""
    traj = bt.paper_trajectory()
    args = {"simulate_batch": (arm2, traj, [], 1.0)}.get(entry, (arm2, traj, 1.0))
    with pytest.raises(bt.InputError, match=rf"^{entry} takes a controller, not a Robot: make "
                                            r"one with boundtrack.make_controller"):
        getattr(bt, entry)(*args)
    with pytest.raises(bt.InputError, match=rf"^{entry} takes a controller, not a str"):
        getattr(bt, entry)("liu_zhu", *args[1:])


def test_a_bad_initial_state_names_its_joint(arm2, paper_gains):
    """q0 / v0 entries are checked per joint by name (a mapping by name too)."""
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    traj = bt.paper_trajectory()
    with pytest.raises(bt.InputError, match=r"q0 of joint 'joint2' is nan rad"):
        bt.simulate(ctrl, traj, 0.1, q0=[0.0, float("nan")])
    with pytest.raises(bt.InputError, match=r"v0: unknown joint\(s\) joint3.*did you mean"):
        bt.simulate_sampled(ctrl, traj, 0.1, v0={"joint3": 1.0})
    with pytest.raises(bt.InputError, match=r"q0: no value for joint\(s\) joint1 \[rad\]"):
        bt.simulate_sampled(ctrl, traj, 0.01, q0={"joint2": 0.1})
    run = bt.simulate_sampled(ctrl, traj, 0.01, q0={"joint2": 0.1, "joint1": -0.2})
    assert run.q[0].tolist() == [-0.2, 0.1]
