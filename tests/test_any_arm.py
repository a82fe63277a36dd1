"""Any arm from a URDF: dynamics identities on UR5 and Panda, locked and continuous joints,
and `boundtrack track --robot NAME` as a new user runs it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.cli.main import main
from boundtrack.model.catalog import ARMS
from boundtrack.model.dynamics import coriolis_matrix, feedforward, gravity, mass_matrix


@pytest.fixture(scope="module", params=["ur5", "panda"])
def arm(request: pytest.FixtureRequest) -> bt.Robot:
    return bt.load_robot(request.param)


def _random_state(robot: bt.Robot, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    lo = np.where(robot.full_circle, -np.pi, robot.lower)
    hi = np.where(robot.full_circle, np.pi, robot.upper)
    return rng.uniform(lo, hi), rng.normal(size=robot.nv), rng.normal(size=robot.nv)


def test_mass_matrix_is_symmetric_positive_definite(arm: bt.Robot) -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        theta, _, _ = _random_state(arm, rng)
        M = mass_matrix(arm, arm.configuration(theta))
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M)[0] > 0


def test_mdot_minus_2c_is_skew_symmetric(arm: bt.Robot) -> None:
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(10):
        theta, v, _ = _random_state(arm, rng)
        Mp = mass_matrix(arm, arm.configuration(theta + h * v))
        Mm = mass_matrix(arm, arm.configuration(theta - h * v))
        Mdot = (Mp - Mm) / (2 * h)
        C = coriolis_matrix(arm, arm.configuration(theta), v)
        S = Mdot - 2 * C
        np.testing.assert_allclose(S, -S.T, atol=1e-6)
        np.testing.assert_allclose(Mdot, C + C.T, atol=1e-6)  # Eq. (3)


def test_rnea_is_m_a_plus_c_v_plus_g(arm: bt.Robot) -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        theta, v, a = _random_state(arm, rng)
        q = arm.configuration(theta)
        lhs = pin.rnea(arm.model, arm.data, q, v, a)
        rhs = mass_matrix(arm, q) @ a + coriolis_matrix(arm, q, v) @ v + gravity(arm, q)
        np.testing.assert_allclose(lhs, rhs, atol=1e-9)
        np.testing.assert_allclose(feedforward(arm, q, v, a), rhs + arm.friction * v, atol=1e-9)


def test_locked_joint_model_is_the_full_model_with_that_joint_held() -> None:
    full = bt.load_robot("ur5", locked_joints={})
    locked = bt.load_robot("ur5", locked_joints={"wrist_3_joint": 0.7})
    assert locked.nv == 5 and "wrist_3_joint" not in locked.joint_names
    rng = np.random.default_rng(3)
    for _ in range(5):
        theta, v, a = _random_state(locked, rng)
        tau5 = pin.rnea(locked.model, locked.data, theta, v, a)
        tau6 = pin.rnea(full.model, full.data, np.r_[theta, 0.7], np.r_[v, 0.0], np.r_[a, 0.0])
        np.testing.assert_allclose(tau5, tau6[:5], atol=1e-10)


def test_arm_with_continuous_joints_tracks_its_default_trajectory() -> None:
    ex = bt.default_experiment("kinova", duration=3.0)
    assert ex.robot.has_continuous
    run = ex.run()
    assert np.all(np.max(np.abs(run.tau), axis=0) <= ex.robot.effort_limit)
    assert np.max(np.abs(run.e[-1])) < np.max(np.abs(run.e[0]))
    # the continuous joints' errors come from the configuration-space difference
    i = int(np.flatnonzero(ex.robot.continuous)[0])
    e = ex.robot.difference(run.q[-1] + np.eye(ex.robot.nv)[i] * 2 * np.pi, run.q_des[-1])
    np.testing.assert_allclose(e, run.e[-1], atol=1e-9)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_track_robot_as_a_new_user(name: str, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / f"{name}.npz"
    assert main(["track", "--robot", name, "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "final tracking error" in text and "every joint inside its effort limit" in text
    run = bt.load_run(out)
    robot = bt.load_robot(name)
    assert run.metadata["mode"] == "sampled" and run.t[-1] == pytest.approx(10.0)
    assert run.dof == robot.nv
    assert np.all(np.max(np.abs(run.tau), axis=0) <= robot.effort_limit)
    assert np.max(np.abs(run.e[-1])) < 2e-3  # [rad], from a 0.1 rad start
    for j in robot.joint_names:
        assert j in text


def test_track_default_out_path_and_written_config(tmp_path: Path, monkeypatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["track", "--robot", "direct_drive_2dof", "--duration", "1",
                 "--write-config", "ex.toml", "--no-progress"]) == 0
    assert (tmp_path / "results/track/direct_drive_2dof.npz").is_file()
    assert main(["track", "ex.toml", "--out", "again.npz", "--no-progress"]) == 0
    a = bt.load_run(tmp_path / "results/track/direct_drive_2dof.npz")
    b = bt.load_run(tmp_path / "again.npz")
    np.testing.assert_allclose(a.tau, b.tau, rtol=1e-9, atol=1e-9)


def test_track_rejects_both_or_neither(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track"]) == 2
    assert "give an experiment file" in capsys.readouterr().err
    assert main(["track", "x.toml", "--robot", "ur5"]) == 2


def test_track_reports_an_exceeded_limit(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "hot.toml"
    cfg.write_text(
        'duration = 0.5\nmode = "sampled"\n[robot]\nname = "direct_drive_2dof"\n'
        '[trajectory]\ntype = "paper"\n[gains]\nkp = [200.0, 100.0]\nkd = [10.0, 10.0]\n'
        '[initial]\nq0 = [1.0, 1.0]\n'
    )
    assert main(["track", str(cfg), "--out", str(tmp_path / "hot.npz"), "--no-progress"]) == 1
    assert "exceeds its effort limit" in capsys.readouterr().err
    assert (tmp_path / "hot.npz").is_file()  # the run is still saved


@pytest.mark.slow
@pytest.mark.parametrize("name", list(ARMS))
def test_every_catalog_arm_tracks_its_default_experiment(name: str) -> None:
    from boundtrack.analysis.metrics import unconverged

    ex = bt.default_experiment(name)
    cert = bt.certify(ex.controller(), ex.trajectory, ex.duration, margin=ex.margin,
                      within_limits=ex.within_limits)
    assert cert.certified
    run = ex.run()
    bound = np.array([j.bound for j in cert.joints])
    assert np.all(np.max(np.abs(run.tau), axis=0) < bound)
    if ex.within_limits:  # the certificate covers the run only inside the limits
        assert np.all(run.q >= ex.robot.lower) and np.all(run.q <= ex.robot.upper)
    # each joint ends within 0.02 [rad] after 10 s from a 0.1 rad start, or track warns of it
    # (dry friction the feedback cannot push: xarm7, z1, the TIAGo arms)
    warned = " ".join(unconverged(run))
    for i, j in enumerate(ex.robot.joint_names):
        assert abs(run.e[-1, i]) < 0.02 or f"joint {j!r} did not converge" in warned, j
