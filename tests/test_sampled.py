"""Sampled-data control: per-tick arithmetic, exact filter, agreement with continuous time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.sim.sampled import SampledController, simulate_sampled


@pytest.fixture
def paper_ctrl(arm2: bt.Robot, paper_gains: bt.Gains) -> bt.TrackingController:
    return bt.make_controller("liu_zhu", arm2, paper_gains)


def test_tick_is_eq14_with_the_exact_zoh_filter(paper_ctrl: bt.TrackingController) -> None:
    tr = bt.paper_trajectory()
    sc = SampledController(paper_ctrl, tr, rate=500.0, horizon=1.0)
    h = 1.0 / 500.0
    filt = paper_ctrl.filter
    rng = np.random.default_rng(3)
    r = None
    for k in range(6):
        t = k * h
        q = rng.normal(size=2)
        tau = sc.compute(t, q)
        qd, vd, ad = tr.evaluate_many(np.arange(501) / 500.0)
        e = qd[k] - q
        if r is None:
            r = filt.initial_state(e, "zero")
        xi = filt.output(e, r)
        expected = paper_ctrl.torque(q, e, xi, vd[k], ad[k])
        np.testing.assert_allclose(tau, expected, rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(sc.e, e)
        np.testing.assert_allclose(sc.xi, xi, rtol=1e-14, atol=1e-12)
        r = filt.discrete_step(r, e, h)
        np.testing.assert_array_equal(sc.r, r)  # bitwise: the same operations


def test_without_table_the_controller_evaluates_the_trajectory(
    paper_ctrl: bt.TrackingController,
) -> None:
    tr = bt.paper_trajectory()
    a = SampledController(paper_ctrl, tr, rate=1000.0, horizon=0.5)
    b = SampledController(paper_ctrl, tr, rate=1000.0)  # a real loop: no horizon known
    q = np.array([0.1, 0.2])
    for k in range(50):
        np.testing.assert_allclose(a.compute(k / 1000.0, q), b.compute(k / 1000.0, q),
                                   rtol=1e-12, atol=1e-12)


def test_reset_restarts_the_filter(paper_ctrl: bt.TrackingController) -> None:
    sc = SampledController(paper_ctrl, bt.paper_trajectory(), rate=1000.0, filter_init="steady")
    q = np.array([0.3, -0.2])
    first = [sc.compute(k / 1000.0, q).copy() for k in range(5)]
    sc.reset()
    again = [sc.compute(k / 1000.0, q).copy() for k in range(5)]
    np.testing.assert_array_equal(first, again)
    # "steady": xi(0) = 0, so the first torque has no derivative part
    sc.reset()
    sc.compute(0.0, q)
    np.testing.assert_allclose(sc.xi, 0.0, atol=1e-12)


def test_clipping_holds_the_effort_limit(arm2: bt.Robot) -> None:
    g = bt.Gains.for_robot(arm2, kp=1000.0, kd=1000.0, u=500)
    ctrl = bt.make_controller("liu_zhu", arm2, g)
    sc = SampledController(ctrl, bt.paper_trajectory(), rate=1000.0, clip=True)
    tau = sc.compute(0.0, np.array([2.0, -2.0]))
    np.testing.assert_array_equal(np.abs(tau), arm2.effort_limit)


@pytest.mark.parametrize("name", ["ur5", "kinova"])
def test_other_arms_and_continuous_joints(name: str) -> None:
    robot = bt.load_robot(name)
    g = bt.Gains.for_robot(robot, kp=5.0, kd=2.0, ke=2.0, kxi=1.0, u=100.0)
    ctrl = bt.make_controller("liu_zhu", robot, g)
    q0 = robot.default_posture()
    tr = bt.RampedSinusoid(offset=q0, ramp=0.0, amplitude=0.1, omega=1.0, rate=1.0)
    sc = SampledController(ctrl, tr, rate=1000.0)
    theta = q0.copy()
    if robot.has_continuous:
        i = int(np.flatnonzero(robot.continuous)[0])
        theta[i] += 2 * np.pi  # the same configuration one turn away: same error, same torque
    np.testing.assert_allclose(sc.compute(0.0, theta), ctrl.torque(
        robot.configuration(q0), np.zeros(robot.nv), np.zeros(robot.nv), *tr.evaluate(0.0)[1:]),
        atol=1e-9)


def test_sampled_runs_converge_to_continuous_time(paper_ctrl: bt.TrackingController) -> None:
    tr = bt.paper_trajectory()
    T = 1.5
    cont = bt.simulate(paper_ctrl, tr, T, rate=1000.0)
    errs = []
    for rate in (250.0, 1000.0, 4000.0):
        run = simulate_sampled(paper_ctrl, tr, T, rate=rate, substeps=1)
        assert run.metadata["mode"] == "sampled"
        step = int(rate / 250)
        e_s = run.e[::step]
        e_c = cont.e[::4][: len(e_s)]
        errs.append(float(np.max(np.abs(e_s - e_c))))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.15 * errs[0] and errs[2] < 0.005  # first order in the period [rad]


def test_substeps_refine_the_plant_integration(paper_ctrl: bt.TrackingController) -> None:
    tr = bt.paper_trajectory()
    a = simulate_sampled(paper_ctrl, tr, 0.5, rate=200.0, substeps=1)
    b = simulate_sampled(paper_ctrl, tr, 0.5, rate=200.0, substeps=4)
    c = simulate_sampled(paper_ctrl, tr, 0.5, rate=200.0, substeps=16)
    assert np.max(np.abs(b.q - c.q)) < np.max(np.abs(a.q - c.q))
    assert b.metadata["integrator"] == {"method": "RK4", "step": 1 / 800, "substeps": 4}


def test_run_samples_ticks_and_saves(paper_ctrl: bt.TrackingController, tmp_path: Path) -> None:
    run = simulate_sampled(paper_ctrl, bt.paper_trajectory(), 0.2, rate=1000.0)
    assert run.t.shape == (201,) and run.tau.shape == (201, 2)
    np.testing.assert_allclose(np.diff(run.t), 1e-3)
    loaded = bt.load_run(run.save(tmp_path / "s.npz"))
    np.testing.assert_array_equal(loaded.tau, run.tau)
    assert loaded.metadata["mode"] == "sampled" and loaded.metadata["rate"] == 1000.0


def test_divergence_stops_with_the_partial_run(arm2: bt.Robot) -> None:
    g = bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[400.0, 400.0], u=500)
    ctrl = bt.make_controller("loria_ortega", arm2, g)
    with pytest.raises(bt.SimulationError) as info:
        simulate_sampled(ctrl, bt.paper_trajectory(), 5.0, rate=100.0, q0=[0.5, 0.5])
    run = info.value.run
    assert run is not None and not run.success and run.t[-1] < 5.0
    assert "diverged" in str(info.value) or "non-finite" in str(info.value)


def test_bad_arguments_are_rejected(paper_ctrl: bt.TrackingController) -> None:
    with pytest.raises(bt.InputError, match="substeps"):
        simulate_sampled(paper_ctrl, bt.paper_trajectory(), 1.0, substeps=0)
    with pytest.raises(bt.InputError, match="control rate"):
        SampledController(paper_ctrl, bt.paper_trajectory(), rate=0.0)


def test_a_real_loop_may_pass_lists_or_other_dtypes(paper_ctrl: bt.TrackingController) -> None:
    a = SampledController(paper_ctrl, bt.paper_trajectory(), rate=1000.0)
    b = SampledController(paper_ctrl, bt.paper_trajectory(), rate=1000.0)
    for k in range(3):
        q = [0.1 * k, -0.2]
        # (lists take the numpy path; float64 arrays may take the compiled one: last-bit equal)
        np.testing.assert_allclose(a.compute(k / 1000.0, q),
                                   b.compute(k / 1000.0, np.array(q)), rtol=1e-13, atol=1e-13)
    c = SampledController(paper_ctrl, bt.paper_trajectory(), rate=1000.0)
    np.testing.assert_allclose(c.compute(0.0, np.array([0.0, -0.25], dtype=np.float32)),
                               SampledController(paper_ctrl, bt.paper_trajectory()).compute(
                                   0.0, [0.0, -0.25]), rtol=1e-13, atol=1e-13)
