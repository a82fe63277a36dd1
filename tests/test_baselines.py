"""The baselines (computed torque, saturated PD + gravity) compute their printed formulas.

Each torque is checked against its formula assembled independently from M(q) (CRBA), C(q, v)
(Pinocchio's Coriolis matrix), G(q) and F_v at random states, on the paper's arm (F_v != 0), UR5
and an arm with continuous joints (Pinocchio configurations of (cos, sin) pairs).
"""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.control.baselines import ComputedTorque, SaturatedPDGravity
from boundtrack.control.law import ControllerSpec
from boundtrack.model.dynamics import coriolis_matrix, gravity, mass_matrix

ARMS = ("direct_drive_2dof", "ur5", "kinova")


@pytest.fixture(scope="module", params=ARMS)
def robot(request: pytest.FixtureRequest) -> bt.Robot:
    return bt.load_robot(request.param)


def _states(robot: bt.Robot, rng: np.random.Generator, k: int = 20):  # noqa: ANN202
    """k random (theta, e, xi, q̇d, q̈d) rows: angles over two turns, large errors and rates."""
    n = robot.nv
    theta = rng.uniform(-2 * np.pi, 2 * np.pi, (k, n))
    e, xi = rng.uniform(-3, 3, (k, n)), rng.uniform(-20, 20, (k, n))
    vd, ad = rng.uniform(-2, 2, (k, n)), rng.uniform(-5, 5, (k, n))
    return theta, e, xi, vd, ad


def _gains(robot: bt.Robot, rng: np.random.Generator, error_gains: bool) -> bt.Gains:
    n = robot.nv
    extra = dict(ke=rng.uniform(1, 4, n), kxi=rng.uniform(1, 4, n)) if error_gains else {}
    return bt.Gains.for_robot(robot, kp=rng.uniform(1, 50, n), kd=rng.uniform(0.5, 10, n),
                              u=300.0, **extra)


def test_computed_torque_is_its_formula(robot, rng) -> None:
    g = _gains(robot, rng, False)
    ctrl = bt.make_controller("computed_torque", robot, g)
    assert isinstance(ctrl, ComputedTorque) and ctrl.overrides_law
    theta, e, xi, vd, ad = _states(robot, rng)
    qs = robot.configuration(theta)
    rows = []
    for q, ek, xk, v, a in zip(qs, e, xi, vd, ad):
        expected = (mass_matrix(robot, q) @ (a + g.kd * xk + g.kp * ek)
                    + coriolis_matrix(robot, q, v) @ v + gravity(robot, q) + robot.friction * v)
        got = ctrl.torque(q, ek, xk, v, a)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
        rows.append(got)
    np.testing.assert_allclose(ctrl.torque_many(qs, e, xi, vd, ad), np.array(rows), rtol=1e-12,
                               atol=1e-12 * np.abs(rows).max())


def test_saturated_pd_gravity_is_its_formula(robot, rng) -> None:
    g = _gains(robot, rng, True)
    ctrl = bt.make_controller("saturated_pd_gravity", robot, g)
    assert isinstance(ctrl, SaturatedPDGravity) and ctrl.overrides_law
    theta, e, xi, vd, ad = _states(robot, rng)
    qs = robot.configuration(theta)
    rows = []
    for q, ek, xk, v, a in zip(qs, e, xi, vd, ad):
        expected = (gravity(robot, q) + g.kp * np.arctan(g.ke * ek)
                    + g.kd * np.arctan(g.kxi * xk))
        got = ctrl.torque(q, ek, xk, v, a)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        # bounded by design: |tau_i| <= |G_i(q)| + (k_pi + k_di) pi/2 whatever e and xi
        assert np.all(np.abs(got) <= np.abs(gravity(robot, q)) + (g.kp + g.kd) * np.pi / 2)
        rows.append(got)
    np.testing.assert_array_equal(ctrl.torque_many(qs, e, xi, vd, ad), np.array(rows))


def test_saturated_pd_gravity_is_bounded_whatever_the_error(arm2, rng) -> None:
    """|tau_i| <= |G_i(q)| + (k_pi + k_di) pi/2 for errors up to 1e9 rad (and xi 500 times)."""
    g = bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2])
    ctrl = bt.make_controller("saturated_pd_gravity", arm2, g)
    for _ in range(500):
        q = rng.uniform(-7, 7, 2)
        scale = 10.0 ** rng.uniform(-3, 9)
        e, xi = rng.normal(0, scale, 2), rng.normal(0, 500 * scale, 2)
        tau = ctrl.torque(q, e, xi, rng.uniform(-10, 10, 2), rng.uniform(-100, 100, 2))
        bound = np.abs(gravity(arm2, q)) + (g.kp + g.kd) * np.pi / 2
        assert np.all(np.abs(tau) <= bound * (1 + 1e-12))


def test_computed_torque_cancels_the_inertia(arm2, rng) -> None:
    """With the model exact, M^-1 (tau - C q̇d - G - F_v q̇d) is the commanded acceleration
    q̈d + K_d xi + K_p e, whatever M(q): the inertia does not enter the error dynamics."""
    g = bt.Gains.for_robot(arm2, kp=[25.0, 100.0], kd=[10.0, 20.0])  # [1/s^2], [1/s]
    ctrl = bt.make_controller("computed_torque", arm2, g)
    theta, e, xi, vd, ad = _states(arm2, rng, 5)
    for q, ek, xk, v, a in zip(theta, e, xi, vd, ad):
        tau = ctrl.torque(q, ek, xk, v, a)
        rest = tau - coriolis_matrix(arm2, q, v) @ v - gravity(arm2, q) - arm2.friction * v
        np.testing.assert_allclose(np.linalg.solve(mass_matrix(arm2, q), rest),
                                   a + g.kd * xk + g.kp * ek, rtol=1e-9)


def test_baseline_specs_name_their_class_and_units() -> None:
    ct, spd = bt.CONTROLLERS["computed_torque"], bt.CONTROLLERS["saturated_pd_gravity"]
    assert ct.cls is ComputedTorque and spd.cls is SaturatedPDGravity
    assert (ct.gain_unit("kp"), ct.gain_unit("kd"), ct.gain_unit("u")) == ("1/s^2", "1/s", "1/s")
    assert spd.gain_unit("kp") == "N.m"
    assert bt.CONTROLLERS["liu_zhu"].cls is bt.TrackingController
    assert "pd_plus" not in bt.CONTROLLERS  # Eq. (39), loria_ortega, is PD+ on positions only


def test_computed_torque_fixes_the_error_gains(arm2) -> None:
    g = bt.Gains.for_robot(arm2, kp=1.0, kd=1.0, ke=[1.0, 2.0])
    with pytest.raises(bt.GainError, match="computed_torque .* fixes error gain K_e"):
        bt.make_controller("computed_torque", arm2, g)


def test_a_spec_whose_class_is_not_a_controller_is_refused() -> None:
    spec = ControllerSpec("mine", "atan", False, "-", "-", controller_class=dict)
    with pytest.raises(bt.InputError, match="subclass of boundtrack.TrackingController"):
        bt.CONTROLLERS.register("mine", spec)
    assert "mine" not in bt.CONTROLLERS
    bad_unit = ControllerSpec("mine", "atan", False, "-", "-", gain_units=(("kq", "1/s"),))
    with pytest.raises(bt.InputError, match="unknown gains \\['kq'\\]"):
        bt.CONTROLLERS.register("mine", bad_unit)


def test_a_registered_subclass_is_what_make_controller_builds(arm2) -> None:
    class Quiet(bt.TrackingController):
        def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
            return np.zeros(self.robot.nv)

    bt.CONTROLLERS.register("quiet", ControllerSpec("quiet", "atan", False, "-", "zero",
                                                    controller_class=Quiet))
    try:
        ctrl = bt.make_controller("quiet", arm2, bt.Gains.for_robot(arm2, kp=1.0, kd=1.0))
        assert type(ctrl) is Quiet and ctrl.name == "quiet"
        run = bt.simulate_sampled(ctrl, bt.paper_trajectory(), 0.01, q0=(0.3, 0.1))
        assert np.max(np.abs(run.tau)) == 0.0
    finally:
        bt.CONTROLLERS.unregister("quiet")


@pytest.mark.parametrize("method", ["analytic", "tight"])
def test_saturated_pd_gravity_is_certified_on_its_gravity_alone(arm2, rng, method) -> None:
    """Its feedforward is G(q): the certified bound is the gravity bound plus (k_p + k_d) p,
    whichever method bounds Eq. (14)'s feedforward (the paper's 2-DOF arm: max |G| is
    48.02 + 1.96 and 1.96 N.m, at q = (pi/2, 0) and q1 + q2 = pi/2, the closed form)."""
    from boundtrack.analysis.certificate import certify

    gains = bt.Gains.for_robot(arm2, kp=[20.0, 4.0], kd=[5.0, 1.0])
    ctrl = bt.make_controller("saturated_pd_gravity", arm2, gains)
    cert = certify(ctrl, bt.paper_trajectory(), 10.0, method=method,
                   **({"time_limit": 5.0} if method == "tight" else {}))
    fb = (gains.kp + gains.kd) * np.pi / 2
    bounds = np.array([j.bound for j in cert.joints])
    np.testing.assert_allclose(bounds - fb, cert.model_bounds.G, rtol=1e-12)
    assert np.all(cert.model_bounds.G >= np.array([48.02 + 1.96, 1.96]) * (1 - 1e-9))
    for _ in range(2000):  # the law's torque never passes the bound
        q, e, xi = rng.uniform(-np.pi, np.pi, 2), rng.normal(0, 3, 2), rng.normal(0, 30, 2)
        tau = ctrl.torque(q, e, xi, np.zeros(2), np.zeros(2))
        assert np.all(np.abs(tau) <= bounds)


def test_saturated_pd_gravity_prints_the_eq16_of_its_own_terms(arm2) -> None:
    """Its Eq. (16) is |G_i| + (k_p + k_d) p: the certificate shows no inertia, Coriolis or
    friction term for it (its law has none) and so never says that Eq. (16) as printed fails
    where its bound holds, and designing against that Eq. (16) gives the gains the certified
    bound gives (the paper's setting: 125.5 N.m with the motion's terms, 59.4 without)."""
    from boundtrack.analysis.certificate import certify, design_gains

    gains = bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2])
    ctrl = bt.make_controller("saturated_pd_gravity", arm2, gains)
    cert = certify(ctrl, bt.paper_trajectory(), 10.0)
    for j in cert.joints:
        assert j.inertia_term == j.coriolis_term == j.friction_term == 0.0
        assert j.eq16 == pytest.approx(j.bound, rel=1e-12) and j.eq16_holds
    eq16 = design_gains(ctrl, bt.paper_trajectory(), 10.0, against="eq16")
    bound = design_gains(ctrl, bt.paper_trajectory(), 10.0)
    np.testing.assert_allclose(eq16.kp, bound.kp, rtol=1e-12)
