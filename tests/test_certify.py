"""The a-priori torque certificate (Eqs. (15)-(16)), gain design, Proposition 1's estimate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.analysis.certificate import (
    attained,
    certify,
    christoffel,
    design_gains,
    feedforward_bound,
    model_bounds,
    proposition1,
)
from boundtrack.cli.main import main
from boundtrack.experiment.config import load_experiment
from boundtrack.sim.sampled import simulate_sampled

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture
def paper_ctrl(arm2: bt.Robot, paper_gains: bt.Gains) -> bt.TrackingController:
    return bt.make_controller("liu_zhu", arm2, paper_gains)


def test_paper_setting_certifies_both_joints(paper_ctrl: bt.TrackingController) -> None:
    cert = certify(paper_ctrl, bt.paper_trajectory(), 10.0)
    assert cert.certified and cert.failing == []
    j1, j2 = cert.joints
    assert j1.bound < 120.0 and j2.bound < 20.0
    # the certified bound never exceeds the printed Eq. (16), which maximizes terms separately
    assert j1.bound <= j1.eq16 and j2.bound <= j2.eq16
    # Eq. (16) as printed with exact maxima: 3.547 x 15.11 + 49.98 + 2.5 x 2.37 + 6 pi/2 + C > 120
    assert j1.eq16 > 120.0 and not j1.eq16_holds
    assert j1.feedback_term == pytest.approx(6.0 * np.pi / 2)


def test_ten_times_the_gains_fails_naming_the_joints(paper_ctrl: bt.TrackingController) -> None:
    big = bt.make_controller("liu_zhu", paper_ctrl.robot, paper_ctrl.gains.scaled(kp=10, kd=10))
    cert = certify(big, bt.paper_trajectory(), 10.0)
    assert not cert.certified and cert.failing == ["joint1", "joint2"]


def test_cli_certify_pass_and_fail(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["certify", str(EXAMPLES / "paper_2dof.toml")]) == 0
    out = capsys.readouterr().out
    assert "method: analytic bound" in out and out.count(" certified") >= 2
    assert "ESTIMATE" in out  # Proposition 1 is labelled as an estimate
    text = (EXAMPLES / "paper_2dof.toml").read_text()
    big = tmp_path / "big.toml"
    big.write_text(text.replace("kp = [4.5, 4.0]", "kp = [45.0, 40.0]")
                   .replace("kd = [1.5, 0.5]", "kd = [15.0, 5.0]"))
    assert main(["certify", str(big)]) == 1
    err = capsys.readouterr().err
    assert "joint 'joint1' is not certified" in err and "joint 'joint2' is not certified" in err


def test_design_writes_certified_gains_as_toml(tmp_path: Path, capsys) -> None:
    out = tmp_path / "designed.toml"
    assert main(["certify", str(EXAMPLES / "paper_2dof.toml"), "--design", "--margin", "0.1",
                 "--out", str(out)]) == 0
    ex = load_experiment(out)
    cert = certify(ex.controller(), ex.trajectory, ex.duration, margin=0.1)
    assert cert.certified
    for j in cert.joints:  # per joint: each at the edge of the margin
        assert j.bound == pytest.approx(0.9 * j.tau_max, rel=1e-6)
    base = load_experiment(EXAMPLES / "paper_2dof.toml").gains
    np.testing.assert_allclose(ex.gains.kd / np.sqrt(ex.gains.kp),  # damping ratios kept
                               base.kd / np.sqrt(base.kp), rtol=1e-9)
    assert main(["certify", str(out)]) == 0
    assert main(["certify", str(EXAMPLES / "paper_2dof.toml"), "--design", "--margin", "0.1",
                 "--keep", "ratio", "--out", str(out)]) == 0
    ex = load_experiment(out)
    np.testing.assert_allclose(ex.gains.kp / ex.gains.kd, [3.0, 8.0])  # ratios kept
    for j in certify(ex.controller(), ex.trajectory, ex.duration, margin=0.1).joints:
        assert j.bound == pytest.approx(0.9 * j.tau_max, rel=1e-6)
    assert "k_p/k_d ratios kept" in out.read_text()


@pytest.mark.parametrize("keep", ["damping", "ratio"])
def test_design_fills_the_room_and_keeps_what_it_says(paper_ctrl: bt.TrackingController,
                                                      keep: str) -> None:
    """(1 - margin) tau_M = feedforward bound + (k_p + k_d) p on every joint, and k_d / sqrt(k_p)
    (damping) or k_p / k_d (ratio) as in the user's gains, for gains scaled up and down."""
    from boundtrack.analysis.certificate import bound_feedforward

    tr = bt.paper_trajectory()
    fw = bound_feedforward(paper_ctrl.robot, tr, 10.0)
    p = paper_ctrl.saturation.p
    for scale in (0.01, 1.0, 50.0):
        g0 = paper_ctrl.gains
        base = bt.Gains.for_robot(paper_ctrl.robot, kp=g0.kp * scale, kd=g0.kd * scale,
                                  ke=g0.ke, kxi=g0.kxi, u=g0.u)
        g = design_gains(paper_ctrl.replaced(gains=base), tr, 10.0, margin=0.05, keep=keep)
        np.testing.assert_allclose(fw.value + (g.kp + g.kd) * p,
                                   0.95 * paper_ctrl.robot.effort_limit, rtol=1e-8)
        if keep == "damping":
            np.testing.assert_allclose(g.kd / np.sqrt(g.kp), base.kd / np.sqrt(base.kp),
                                       rtol=1e-9)
        else:
            np.testing.assert_allclose(g.kp / g.kd, base.kp / base.kd, rtol=1e-9)


def test_design_keeping_damping_converges_faster_on_an_overdamped_joint() -> None:
    """A unit inertia with k_d = 4 sqrt(k_p) (damping ratio 2): given four times the room,
    keeping the damping ratio speeds the slowest mode up (its rate (k_d - sqrt(k_d^2 - 4 k_p))
    / 2 grows as sqrt(k_p)); keeping k_p / k_d slows it down (rate -> k_p / k_d)."""
    def slow_rate(kp: float, kd: float) -> float:
        return (kd - np.sqrt(kd * kd - 4.0 * kp)) / 2.0

    kp, kd, R = 1.0, 4.0, 20.0  # R = 4 (k_p + k_d)
    x = 2.0 * R / (kd + np.sqrt(kd**2 + 4.0 * kp * R))
    s = R / (kp + kd)
    assert slow_rate(kp * x * x, kd * x) == pytest.approx(x * slow_rate(kp, kd))
    assert slow_rate(kp * x * x, kd * x) > slow_rate(kp, kd) > slow_rate(kp * s, kd * s)


def test_uniform_design_keeps_ratios_between_joints(paper_ctrl: bt.TrackingController) -> None:
    g = design_gains(paper_ctrl, bt.paper_trajectory(), 10.0, margin=0.05, per_joint=False,
                     keep="ratio")
    s = g.kp / paper_ctrl.gains.kp
    np.testing.assert_allclose(g.kd / paper_ctrl.gains.kd, s)
    assert s[0] == pytest.approx(s[1])
    g2 = design_gains(paper_ctrl, bt.paper_trajectory(), 10.0, margin=0.05, per_joint=False)
    x = g2.kd / paper_ctrl.gains.kd  # one factor on K_d, its square on K_p
    np.testing.assert_allclose(g2.kp / paper_ctrl.gains.kp, x**2)
    assert x[0] == pytest.approx(x[1])
    cert2 = certify(bt.make_controller("liu_zhu", paper_ctrl.robot, g2), bt.paper_trajectory(),
                    10.0, margin=0.05)
    assert max(j.bound / j.tau_max for j in cert2.joints) == pytest.approx(0.95, rel=1e-6)
    cert = certify(bt.make_controller("liu_zhu", paper_ctrl.robot, g), bt.paper_trajectory(),
                   10.0, margin=0.05)
    assert cert.certified
    assert max(j.bound / j.tau_max for j in cert.joints) == pytest.approx(0.95, rel=1e-6)


def test_design_fails_when_the_feedforward_needs_the_whole_limit(arm2: bt.Robot,
                                                                 paper_gains: bt.Gains) -> None:
    fast = bt.Sinusoid(center=0.0, amplitude=[1.0, 0.1], omega=[8.0, 1.0])
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    with pytest.raises(bt.CheckFailed,
                       match="inertia on joint 'joint1': .* a slower trajectory"):
        design_gains(ctrl, fast, 5.0)


def test_two_dof_bounds_are_the_exact_maxima(arm2: bt.Robot) -> None:
    mb = model_bounds(arm2)
    np.testing.assert_allclose(mb.m_row, [np.hypot(3.54, 0.23), np.hypot(0.23, 0.11)], rtol=1e-9)
    np.testing.assert_allclose(mb.G, [48.02 + 1.96, 1.96], rtol=1e-9)


@pytest.mark.parametrize(
    "name, kwargs",
    [("direct_drive_2dof", {}), ("ur5", {}), ("panda", {}), ("kinova", {}),
     ("panda", {"locked_joints": {}}),  # with its two prismatic fingers
     ("baxter", {})],  # a tree: two arms on one torso
)
def test_analytic_bounds_hold_at_random_configurations(name: str, kwargs: dict) -> None:
    robot = bt.load_robot(name, **kwargs)
    mb = model_bounds(robot)
    rng = np.random.default_rng(7)
    for _ in range(60):
        theta = rng.uniform(-2 * np.pi, 2 * np.pi, robot.nv)  # limits or not: bounds are global
        theta = np.where(robot.revolute, theta, np.clip(theta, robot.lower, robot.upper))
        q = robot.configuration(theta)
        M = pin.crba(robot.model, robot.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        G = pin.computeGeneralizedGravity(robot.model, robot.data, q)
        assert np.all(np.abs(M) <= mb.M + 1e-9)
        assert np.all(np.abs(G) <= mb.G + 1e-9)
        assert np.all(np.abs(christoffel(robot, q)) <= mb.Gamma + 1e-9)


def test_christoffel_symbols_give_the_coriolis_torque(arm2: bt.Robot) -> None:
    rng = np.random.default_rng(1)
    q, v = rng.normal(size=2), rng.normal(size=2)
    gam = christoffel(arm2, q)
    cv = pin.rnea(arm2.model, arm2.data, q, v, np.zeros(2)) - pin.computeGeneralizedGravity(
        arm2.model, arm2.data, q)
    np.testing.assert_allclose(np.einsum("ijk,j,k->i", gam, v, v), cv, atol=1e-12)
    # the paper's printed C: (C v)_1 = -0.12 sin q2 (2 q1' q2' + q2'^2), (C v)_2 = 0.12 sin q2 q1'^2
    s = np.sin(q[1])
    np.testing.assert_allclose(cv, [-0.12 * s * (2 * v[0] * v[1] + v[1] ** 2),
                                    0.12 * s * v[0] ** 2], atol=1e-9)


def test_attained_values_lie_below_the_bounds() -> None:
    robot = bt.load_robot("ur5")
    mb, at = model_bounds(robot), attained(robot, samples=60, polish=1)
    assert np.all(at.m_row <= mb.m_row + 1e-9) and np.all(at.G <= mb.G + 1e-9)
    assert np.all(at.k_c_row <= mb.k_c + 1e-9)
    assert at.G[1] > 0.9 * mb.G[1]  # the shoulder's gravity bound is nearly attained


def test_random_large_initial_errors_never_exceed_the_certified_bound(
    paper_ctrl: bt.TrackingController,
) -> None:
    tr = bt.paper_trajectory()
    cert = certify(paper_ctrl, tr, 3.0)
    bound = np.array([j.bound for j in cert.joints])
    rng = np.random.default_rng(2024)
    peaks = []
    for k in range(8):
        scale = 1.0 if k < 4 else 30.0  # large ones: tens of radians off, fast
        q0 = rng.uniform(-np.pi, np.pi, 2) * scale
        v0 = rng.uniform(-5, 5, 2) * (1 if k < 4 else 4)
        if k % 2:
            run = bt.simulate(paper_ctrl, tr, 1.0, q0=q0, v0=v0)
        else:
            run = simulate_sampled(paper_ctrl, tr, 3.0, rate=2000.0, q0=q0, v0=v0)
        peaks.append(np.max(np.abs(run.tau), axis=0))
    peaks = np.array(peaks)
    assert np.all(peaks < bound), (peaks, bound)
    assert np.all(peaks.max(axis=0) > 0.5 * np.array([9.4, 7.0]))  # the feedback did saturate


def test_ur5_default_setting_holds_its_bound_from_random_errors() -> None:
    from boundtrack.experiment.config import default_experiment

    ex = default_experiment("ur5", duration=1.0)
    ctrl = ex.controller()
    cert = certify(ctrl, ex.trajectory, ex.duration, margin=ex.margin)
    assert cert.certified
    bound = np.array([j.bound for j in cert.joints])
    rng = np.random.default_rng(5)
    for _ in range(3):
        q0 = ex.trajectory.evaluate(0.0)[0] + rng.uniform(-1.5, 1.5, 6)
        run = simulate_sampled(ctrl, ex.trajectory, 1.0, q0=q0, v0=rng.uniform(-1, 1, 6))
        assert np.all(np.max(np.abs(run.tau), axis=0) < bound)


def test_feedforward_bound_covers_the_sampled_feedforward(arm2: bt.Robot) -> None:
    from boundtrack.model.dynamics import feedforward

    tr = bt.paper_trajectory()
    ff, _, _ = feedforward_bound(arm2, tr, 10.0)
    rng = np.random.default_rng(3)
    t = rng.uniform(0, 10, 400)
    q, v, a = tr.evaluate_many(t)
    worst = np.zeros(2)
    for k in range(t.size):
        theta = rng.uniform(-np.pi, np.pi, 2)
        worst = np.maximum(worst, np.abs(feedforward(arm2, theta, v[k], a[k])))
    assert np.all(worst <= ff)


def test_proposition1_uses_the_papers_alphas(paper_ctrl: bt.TrackingController) -> None:
    eta, kc, qdn = 0.5, 0.2, 5.0
    p = proposition1(paper_ctrl, qdn, eta, kc)
    sigma_m = 2.0  # K_xi = diag{3, 2}
    assert p.alpha1 == pytest.approx(1.0, abs=1e-6)
    assert p.alpha2 == pytest.approx(sigma_m * eta / np.arctan(sigma_m * eta), rel=1e-6)
    expected = 0.5 / 3 + 0.2 / 9 - kc * qdn * (p.alpha2 / 2) ** 2
    assert p.t1 == pytest.approx(expected, rel=1e-9)
    assert not p.holds and p.eta_max == 0.0
    weak = proposition1(paper_ctrl, 0.1, eta, 0.05)
    assert weak.holds and 0 < weak.eta_max < np.inf
    assert "ESTIMATE" in weak.describe()


def test_margin_is_validated(paper_ctrl: bt.TrackingController) -> None:
    with pytest.raises(bt.InputError, match="margin"):
        certify(paper_ctrl, bt.paper_trajectory(), 1.0, margin=1.5)


@pytest.mark.slow
def test_certified_bound_holds_for_random_certified_settings() -> None:
    """Property: for random gains the certificate accepts, runs from random initial states
    (errors up to 20 rad, speeds up to 20 rad/s) never exceed the certified bound."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    arm2 = bt.load_robot("direct_drive_2dof")
    tr = bt.paper_trajectory()
    pos = st.floats(0.05, 1.0)

    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(fp=pos, fd=pos, ke=st.floats(1.0, 10.0), kxi=st.floats(1.0, 10.0),
           u=st.floats(20.0, 800.0), q0=st.lists(st.floats(-20, 20), min_size=2, max_size=2),
           v0=st.lists(st.floats(-20, 20), min_size=2, max_size=2))
    def check(fp, fd, ke, kxi, u, q0, v0) -> None:
        base = bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=ke, kxi=kxi, u=u)
        top = design_gains(bt.make_controller("liu_zhu", arm2, base), tr, 2.0, margin=0.0)
        g = bt.Gains.for_robot(arm2, kp=top.kp * fp, kd=top.kd * fd, ke=ke, kxi=kxi, u=u)
        ctrl = bt.make_controller("liu_zhu", arm2, g)
        cert = certify(ctrl, tr, 2.0)
        assert cert.certified
        run = simulate_sampled(ctrl, tr, 2.0, rate=2000.0, q0=q0, v0=v0)
        bound = np.array([j.bound for j in cert.joints])
        assert np.all(np.max(np.abs(run.tau), axis=0) < bound)

    check()


def test_design_against_the_printed_eq16(paper_ctrl: bt.TrackingController) -> None:
    tr = bt.paper_trajectory()
    g = design_gains(paper_ctrl, tr, 10.0, margin=0.0, against="eq16")
    cert = certify(bt.make_controller("liu_zhu", paper_ctrl.robot, g), tr, 10.0)
    assert cert.certified and all(j.eq16_holds for j in cert.joints)
    for j in cert.joints:
        assert j.eq16 == pytest.approx(j.tau_max, rel=1e-8)
    with pytest.raises(bt.CheckFailed, match="joint1"):  # 116 N.m of feedforward terms > 114
        design_gains(paper_ctrl, tr, 10.0, margin=0.05, against="eq16")


def test_proposition1_names_the_gain_and_speed_at_which_it_would_hold(
        paper_ctrl: bt.TrackingController) -> None:
    """T1 is affine in min K_d and in ||q̇d||max: at the values reported it is zero."""
    prop = proposition1(paper_ctrl, 5.041, 0.1951, 0.1957)
    assert not prop.holds
    # hand computation: T1 = 0.5/3 + 0.2 (1/3)^2 - 0.1957 x 5.041 (a2/2)^2
    a2 = prop.alpha2
    assert prop.t1 == pytest.approx(0.5 / 3 + 0.2 / 9 - 0.1957 * 5.041 * (a2 / 2) ** 2, rel=1e-12)
    g = paper_ctrl.gains
    s = prop.kd_needed / float(np.min(g.kd))
    raised = bt.make_controller("liu_zhu", paper_ctrl.robot, g.scaled(kd=s))
    assert proposition1(raised, 5.041, 0.1951, 0.1957).t1 == pytest.approx(0.0, abs=1e-12)
    slower = proposition1(paper_ctrl, prop.qd_norm_allowed, 0.1951, 0.1957)
    assert slower.t1 == pytest.approx(0.0, abs=1e-12)
    text = prop.describe()
    assert "sufficient condition" in text and "may still converge" in text
    assert f"{prop.kd_needed:.4g}" in text and "rad/s" in text


def test_an_unknown_method_suggests_the_closest(paper_ctrl) -> None:
    from boundtrack.analysis.certificate import certify
    from boundtrack.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match="did you mean 'tight'.*known: analytic, tight"):
        certify(paper_ctrl, bt.paper_trajectory(), 1.0, method="tigth")


def test_no_room_on_the_analytic_bound_names_the_tight_one(paper_ctrl) -> None:  # noqa: ANN001
    """When the analytic bound leaves no torque for feedback, the message says the tight bound
    may (on a 4-joint arm a Coriolis term of 111 N.m took the yaw's 108 N.m where the tight
    bound of its whole feedforward was 39.5 N.m); a design already on it does not say so."""
    from dataclasses import replace

    from boundtrack.analysis.certificate import bound_feedforward

    fast = bt.Sinusoid(center=[0.7, -1.2], amplitude=[0.06, 0.08], omega=[40.0, 55.0])
    with pytest.raises(bt.CheckFailed, match=r"the tight bound \(--method tight"):
        design_gains(paper_ctrl, fast, 3.0)
    fw = bound_feedforward(paper_ctrl.robot, fast, 3.0)
    with pytest.raises(bt.CheckFailed) as err:
        design_gains(paper_ctrl, fast, 3.0, feedforward=replace(fw, method="tight"))
    assert "--method tight" not in str(err.value)


def test_the_table_prints_huge_numbers_in_their_columns(arm2) -> None:
    """A URDF's placeholder effort limit (1e300 N.m) and the gains designed on it gave 300-digit
    fixed-point cells that ran together; such cells are in three significant digits, each
    after a space, so every row splits into the header's columns."""
    big = bt.load_robot("direct_drive_2dof", effort_limit=1e300)
    g = bt.Gains.for_robot(big, kp=[1e299, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2], u=500)
    table = bt.certify(bt.make_controller("liu_zhu", big, g), bt.paper_trajectory(),
                       10.0).table()
    head, first, second = table.splitlines()
    assert len(first) < 2 * len(head)
    cells = first.split()
    assert cells[:1] == ["joint1"] and "1.57e+299" in cells and "certified" in cells
    assert len(cells) == len(second.split())  # one cell per column, as in an ordinary row
