"""Trajectories: analytic derivatives, guaranteed bounds (Eq. (9)), CSV splines, joint limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.control.trajectories import (
    MinimumJerk,
    RampedSinusoid,
    Sinusoid,
    SplineTrajectory,
    check_limits,
    make_trajectory,
    paper_trajectory,
    spline_from_csv,
)


def _families() -> dict[str, bt.Trajectory]:
    return {
        "paper": paper_trajectory(),
        "ramped": RampedSinusoid(offset=[0.1, -0.2, 0.3], ramp=[0.2, 0.0, -0.1],
                                 amplitude=[0.3, 0.5, 0.1], omega=[2.0, 1.0, 4.0],
                                 rate=[1.0, 3.0, 0.5]),
        "sinusoid": Sinusoid(center=[0.1, -0.4], amplitude=[0.5, 0.2], omega=[1.5, 3.0],
                             phase=[0.3, -1.0]),
        "minimum_jerk": MinimumJerk(times=[0.0, 1.0, 2.5, 3.0],
                                    waypoints=[[0.0, 0.0], [0.5, -0.3], [0.2, 0.4], [0.2, 0.0]]),
        "spline": SplineTrajectory([0.0, 0.7, 1.5, 2.2, 3.0],
                                   [[0.0, 1.0], [0.4, 0.8], [-0.2, 0.3], [0.1, 0.5], [0.3, 0.2]]),
    }


FAMILIES = _families()


@pytest.mark.parametrize("name", list(FAMILIES))
def test_derivatives_match_finite_differences(name: str) -> None:
    tr = FAMILIES[name]
    t = np.linspace(0.013, 2.9, 97)
    h = 1e-5
    q, qd, qdd = tr.evaluate_many(t)
    qp, qdp, _ = tr.evaluate_many(t + h)
    qm, qdm, _ = tr.evaluate_many(t - h)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * h), atol=1e-5)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_scalar_and_vector_evaluation_agree(name: str) -> None:
    tr = FAMILIES[name]
    t = np.array([0.0, 0.5, 1.25, 2.0, 4.0])
    many = tr.evaluate_many(t)
    for k, tk in enumerate(t):
        one = tr.evaluate(float(tk))
        for a, b in zip(one, many):
            np.testing.assert_allclose(a, b[k], atol=1e-14)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_jerk_and_eq9_bounds_hold_on_a_dense_grid(name: str) -> None:
    tr = FAMILIES[name]
    T = 3.0
    b = tr.bounds(T, spacing=0.01)  # a coarse grid: the correction must cover the gaps
    assert b.jerk_guaranteed
    t = np.linspace(0.0, T, 300_001)
    q, qd, qdd = tr.evaluate_many(t)
    jerk_fd = np.abs(np.diff(qdd, axis=0)) / (t[1] - t[0])
    assert np.all(jerk_fd.max(axis=0) <= b.jerk * (1 + 1e-6) + 1e-9)
    assert np.all(np.abs(qdd).max(axis=0) <= b.qdd_abs)
    assert np.all(np.abs(qd).max(axis=0) <= b.qd_abs)
    assert np.all(q.min(axis=0) >= b.q_min) and np.all(q.max(axis=0) <= b.q_max)
    assert np.linalg.norm(qdd, axis=1).max() <= b.qdd_norm
    assert np.linalg.norm(qd, axis=1).max() <= b.qd_norm
    assert np.linalg.norm(q, axis=1).max() <= b.q_norm
    # and they are tight: within 3 % of the dense maxima
    assert b.qdd_norm <= 1.03 * np.linalg.norm(qdd, axis=1).max()


def test_sinusoid_jerk_bound_is_exact() -> None:
    s = Sinusoid(center=0.0, amplitude=[0.5, 0.2], omega=[1.5, 3.0])
    np.testing.assert_allclose(s.jerk_bound(), [0.5 * 1.5**3, 0.2 * 27.0])


def test_paper_trajectory_starts_at_rest_at_its_offset() -> None:
    q, qd, qdd = paper_trajectory().evaluate(0.0)
    np.testing.assert_allclose(q, np.deg2rad([5.0, 10.0]))
    np.testing.assert_array_equal(qd, 0.0)
    np.testing.assert_array_equal(qdd, 0.0)


PAPER_FILES = {
    "inline": 'trajectory = { type = "paper" }\n[robot]\nname = "direct_drive_2dof"\n',
    "table": '[robot]\nname = "direct_drive_2dof"\n[trajectory]\ntype = "paper"\n',
}


@pytest.mark.parametrize("form", list(PAPER_FILES))
def test_track_prints_and_writes_the_paper_trajectory_as_the_paper_s(
        form: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A file asking for type = "paper" is printed as the paper's, not 'ramped_sinusoid', and
    --write-config writes type = "paper", which reads back to the same trajectory."""
    import tomllib

    from boundtrack.cli.main import main
    from boundtrack.experiment.config import load_experiment

    path = tmp_path / "paper.toml"
    path.write_text("duration = 0.01\nmode = \"continuous\"\n" + PAPER_FILES[form])
    written = tmp_path / "written.toml"
    assert main(["track", str(path), "--out", str(tmp_path / "run.npz"), "--no-progress",
                 "--write-config", str(written)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.endswith(", trajectory paper (a ramped sinusoid: the paper's q_d1, q_d2)")
    assert tomllib.loads(written.read_text())["trajectory"] == {"type": "paper"}
    again = load_experiment(written).trajectory
    t = np.linspace(0.0, 10.0, 41)
    for a, b in zip(again.evaluate_many(t), paper_trajectory().evaluate_many(t)):
        np.testing.assert_array_equal(a, b)
    assert bt.load_run(tmp_path / "run.npz").metadata["trajectory"]["type"] == "paper"


def test_an_experiment_of_the_paper_trajectory_from_python_writes_type_paper(
        arm2: bt.Robot, paper_gains: bt.Gains, tmp_path: Path) -> None:
    """Experiment(trajectory=paper_trajectory()) written to TOML says type = "paper" (not the
    ramped_sinusoid it is built from) and reads back to the same trajectory."""
    import tomllib

    from boundtrack.experiment.config import Experiment, load_experiment

    ex = Experiment(robot=arm2, trajectory=paper_trajectory(), gains=paper_gains,
                    controller_name="liu_zhu", duration=1.0,
                    robot_spec={"name": "direct_drive_2dof"})
    path = tmp_path / "ex.toml"
    path.write_text(ex.to_toml("from Python"))
    assert tomllib.loads(path.read_text())["trajectory"] == {"type": "paper"}
    again = load_experiment(path).trajectory
    t = np.linspace(0.0, 10.0, 41)
    for a, b in zip(again.evaluate_many(t), ex.trajectory.evaluate_many(t)):
        np.testing.assert_array_equal(a, b)
    # the same numbers given as a ramped_sinusoid are what the user asked: ramped_sinusoid
    ramped = make_trajectory("ramped_sinusoid", **{k: getattr(again, k).tolist() for k in (
        "offset", "ramp", "amplitude", "omega", "rate")})
    assert ramped.describe()["type"] == "ramped_sinusoid" and ramped.title() == "ramped_sinusoid"


def test_minimum_jerk_passes_waypoints_at_rest_and_holds_the_end() -> None:
    tr = FAMILIES["minimum_jerk"]
    for tk, pk in zip(tr.times, tr.waypoints):
        q, qd, qdd = tr.evaluate(float(tk))
        np.testing.assert_allclose(q, pk, atol=1e-14)
        np.testing.assert_allclose(qd, 0.0, atol=1e-14)
        np.testing.assert_allclose(qdd, 0.0, atol=1e-12)
    q, qd, _ = tr.evaluate(10.0)
    np.testing.assert_allclose(q, tr.waypoints[-1])
    np.testing.assert_array_equal(qd, 0.0)
    # peak speed of one quintic move is 15/8 |dp| / T
    _, qd, _ = tr.evaluate(0.5)
    np.testing.assert_allclose(qd, 1.875 * np.array([0.5, -0.3]) / 1.0)


def test_spline_interpolates_and_is_at_rest_at_both_ends() -> None:
    tr = FAMILIES["spline"]
    q, _, _ = tr.evaluate_many(tr.times)
    np.testing.assert_allclose(q, tr.points, atol=1e-12)
    for t in (tr.times[0], tr.times[-1], 5.0, -1.0):
        _, qd, qdd = tr.evaluate(float(t))
        np.testing.assert_allclose(qd, 0.0, atol=1e-10)
        np.testing.assert_allclose(qdd, 0.0, atol=1e-8)


def test_spline_from_csv_reorders_joints_and_converts_degrees(tmp_path: Path) -> None:
    p = tmp_path / "wp.csv"
    p.write_text("# waypoints\nt,joint2 [deg],joint1\n0,0,0.0\n1.0,90,0.5\n2.5,45,0.25\n")
    tr = spline_from_csv(p, joint_names=["joint1", "joint2"])
    np.testing.assert_allclose(tr.points, [[0, 0], [0.5, np.pi / 2], [0.25, np.pi / 4]])
    q, _, _ = tr.evaluate(1.0)
    np.testing.assert_allclose(q, [0.5, np.pi / 2], atol=1e-12)


@pytest.mark.parametrize(
    "text, message",
    [
        ("t,joint1,joint2\n0,0,0\n1,0.1\n", "line 3: 2 values but the header has 3"),
        ("t,joint1,joint2\n0,0,0\n1,abc,0\n", "line 3, column 'joint1': 'abc' is not a number"),
        ("t,joint1,joint2\n0,0,0\n0,1,0\n", "line 3: time 0 s does not come after 0 s"),
        ("time,joint1,elbow\n0,0,0\n1,1,0\n", "column\\(s\\) elbow are not joints.*joint1, joint2"),
        ("q,joint1,joint2\n0,0,0\n", "line 1: the first column must be the time"),
        ("t,joint1,joint2\n0,0,0\n", "at least two waypoints"),
    ],
)
def test_bad_csv_names_the_line_and_the_fix(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(bt.ConfigError, match=message):
        spline_from_csv(p, joint_names=["joint1", "joint2"])


def test_check_limits_names_joint_and_time(arm2: bt.Robot) -> None:
    fast = Sinusoid(center=0.0, amplitude=[0.1, 2.0], omega=[1.0, 8.0])
    with pytest.raises(bt.TrajectoryError, match=r"joint 'joint2' exceeds its velocity limit 10 "
                       r"rad/s at t = 0 s"):
        check_limits(arm2, fast, 2.0)
    far = MinimumJerk(times=[0.0, 2.0], waypoints=[[0.0, 0.0], [7.0, 0.0]])
    with pytest.raises(bt.TrajectoryError, match=r"^joint 'joint1' leaves its position limits "
                       r"\[-6.283, 6.283\] rad at t = 1.5\d* s \(q_d = 6.28\d* rad\)\nslow"):
        check_limits(arm2, far, 2.0)
    check_limits(arm2, paper_trajectory(), 10.0)  # the paper's trajectory is inside


def test_check_limits_rejects_wrong_joint_count(arm2: bt.Robot) -> None:
    with pytest.raises(bt.TrajectoryError, match="3 joints, robot direct_drive_2dof has 2"):
        check_limits(arm2, FAMILIES["ramped"], 1.0)


def test_make_trajectory_validates_keys() -> None:
    tr = make_trajectory("sinusoid", center=0.0, amplitude=[0.1, 0.2], omega=1.0)
    assert tr.dof == 2
    with pytest.raises(bt.TrajectoryError,
                       match="unknown parameter 'freq'; valid parameters: center"):
        make_trajectory("sinusoid", center=0.0, amplitude=0.1, freq=1.0)
    with pytest.raises(bt.UnknownNameError, match="minimum_jerk"):
        make_trajectory("cubic")


def test_ragged_parameters_are_rejected() -> None:
    with pytest.raises(bt.TrajectoryError, match="amplitude has 3 values, expected 2"):
        Sinusoid(center=[0.0, 0.0], amplitude=[1.0, 2.0, 3.0], omega=1.0)
    with pytest.raises(bt.TrajectoryError, match="times must increase strictly"):
        MinimumJerk(times=[0.0, 1.0, 1.0], waypoints=[[0.0], [1.0], [2.0]])


def test_spline_joint_names_must_match_its_columns() -> None:
    """One name per column of waypoints: a list of another length is refused, naming both."""
    with pytest.raises(bt.TrajectoryError, match=r"spline: 1 joint names \(a\) for waypoints "
                                                 r"of 2 joints; give one name per column"):
        bt.SplineTrajectory([0.0, 1.0], np.zeros((2, 2)), joint_names=["a"])
    assert bt.SplineTrajectory([0.0, 1.0], np.zeros((2, 2)),
                               joint_names=["a", "b"]).joint_names == ["a", "b"]


def test_degrees_are_for_angles_a_prismatic_column_stays_in_metres(tmp_path: Path) -> None:
    """On a SCARA with a prismatic quill (metres), unit = "deg" converts the revolute joints'
    columns only: 0.10 m stays 0.10 m (before, it was read as 0.10 deg = 0.0017 m), in a CSV
    and in inline points alike; a [deg] suffix on the quill's column is refused, naming it."""
    robot = bt.load_urdf(Path(__file__).parent / "data" / "scara.urdf")
    assert robot.position_units == ["rad", "rad", "m"]
    p = tmp_path / "wp.csv"
    p.write_text("t,j1,j2,quill\n0,0,0,0.05\n1,10,20,0.10\n2,0,0,0.05\n")
    tr = spline_from_csv(p, robot.joint_names, unit="deg", joint_units=robot.position_units)
    np.testing.assert_allclose(tr.points[1], [np.deg2rad(10), np.deg2rad(20), 0.10])
    p.write_text("t,j1,j2,quill [deg]\n0,0,0,0.05\n1,10,20,0.10\n")
    with pytest.raises(bt.ConfigError, match=r"column 'quill \[deg\]': joint 'quill' is "
                                             r"prismatic, its positions are in m"):
        spline_from_csv(p, robot.joint_names, joint_units=robot.position_units)
    toml = tmp_path / "scara.toml"
    toml.write_text(f'duration = 2.0\n[robot]\npath = "{robot.source}"\n[trajectory]\n'
                    'type = "spline"\ntimes = [0.0, 1.0, 2.0]\n'
                    'points = [[0, 0, 0.05], [10, 20, 0.10], [0, 0, 0.05]]\nunit = "deg"\n')
    q, _, _ = bt.load_experiment(toml).trajectory.evaluate(1.0)
    np.testing.assert_allclose(q, [np.deg2rad(10), np.deg2rad(20), 0.10], atol=1e-12)


@pytest.mark.parametrize("spacing", [0.0, -1e-3, float("nan"), "1ms"])
def test_a_time_grid_spacing_that_is_not_a_positive_time_is_refused(spacing) -> None:
    """``spacing=`` of certify / check_limits / the bounds: 0 divided by zero inside (a
    ZeroDivisionError from certify); now refused, naming it and its unit."""
    from boundtrack.control.trajectories import time_grid

    with pytest.raises(bt.TrajectoryError, match=r"^spacing \(of the time grid\) \[s\] must be"):
        time_grid(10.0, spacing)
    robot = bt.load_robot("direct_drive_2dof")
    ctrl = bt.make_controller("liu_zhu", robot, bt.Gains.for_robot(robot, kp=4.5, kd=1.5))
    with pytest.raises(bt.TrajectoryError, match=r"spacing \(of the time grid\)"):
        bt.certify(ctrl, bt.paper_trajectory(), 10.0, spacing=spacing)
    assert time_grid(10.0, 0.5).size == 2001  # at least 2001 points, as before
