"""Experiment files in TOML: reading, validation with the valid keys, writing, defaults."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.experiment.config import (
    SCHEMA,
    default_experiment,
    dumps,
    experiment_from_dict,
    load_experiment,
)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _paper_dict() -> dict:
    return {
        "duration": 2.0,
        "controller": "liu_zhu",
        "mode": "continuous",
        "robot": {"name": "direct_drive_2dof"},
        "trajectory": {"type": "paper"},
        "gains": {"kp": [4.5, 4.0], "kd": [1.5, 0.5], "ke": [3, 2], "kxi": [3, 2], "u": 500},
        "initial": {"q0": [0.0, 0.0]},
    }


@pytest.mark.parametrize("name", ["paper_2dof", "ur5", "panda", "ur5_waypoints"])
def test_example_files_load_and_certify(name: str) -> None:
    ex = load_experiment(EXAMPLES / f"{name}.toml")
    cert = bt.certify(ex.controller(), ex.trajectory, ex.duration, margin=ex.margin)
    assert cert.certified, cert.table()


def test_paper_example_is_the_papers_setting(arm2: bt.Robot, paper_gains: bt.Gains) -> None:
    ex = load_experiment(EXAMPLES / "paper_2dof.toml")
    for k in ("kp", "kd", "ke", "kxi", "u"):
        np.testing.assert_array_equal(getattr(ex.gains, k), getattr(paper_gains, k))
    np.testing.assert_array_equal(ex.initial_state()[0], [0.0, 0.0])
    assert ex.mode == "continuous" and ex.duration == 10.0 and ex.filter_init == "zero"


@pytest.mark.parametrize(
    "section, key, message",
    [
        ("", "durations",
         "unknown key 'durations' in the top level; did you mean 'duration'. "
         "valid keys: duration,"),
        ("gains", "kv", "unknown key 'kv' in \\[gains\\]; valid keys: kp, kd, ke, kxi, u"),
        ("initial", "q_0",
         "in \\[initial\\]; did you mean 'q0'. valid keys: q0, offset, v0, filter"),
        ("trajectory", "amplitude", "in \\[trajectory\\]; valid keys: type$"),
        # one letter off a two-letter key: difflib's ratio (0.5) is below its cutoff
        ("initial", "qo", "in \\[initial\\]; did you mean 'q0'. valid keys: q0,"),
        ("initial", "vO", "in \\[initial\\]; did you mean 'v0'. valid keys: q0,"),
        ("robot", "urdf", "in \\[robot\\]; valid keys: name, path, locked_joints"),
    ],
)
def test_unknown_keys_are_rejected_with_the_valid_ones(section: str, key: str,
                                                       message: str) -> None:
    data = _paper_dict()
    (data[section] if section else data)[key] = 1.0
    with pytest.raises(bt.ConfigError, match=message):
        experiment_from_dict(data)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.update(mode="fast"),
         "unknown simulation mode 'fast'; known: continuous, sampled"),
        (lambda d: d.update(controller="pid"), "controller 'pid' is unknown; valid: liu_zhu"),
        (lambda d: d.update(duration=-1), "duration \\[s\\] must be a positive finite number"),
        (lambda d: d["gains"].pop("kd"), "\\[gains\\] needs kp and kd"),
        (lambda d: d["robot"].update(path="x.urdf"), "exactly one of name"),
        (lambda d: d["initial"].update(q0=[7.0, 0.0]), "q0 of joint 'joint1' is 7 rad, outside"),
        # the paper's q_d1(0) = 5 deg = 0.08727 rad, 7 rad more is outside +-2 pi: both parts named
        (lambda d: d["initial"].update(q0="start", offset=[7.0, 0.0]),
         "q0 of joint 'joint1' is 7.087 rad \\(q_d\\(0\\) = 0.08727 rad plus \\[initial\\] offset "
         "7 rad\\), outside"),
        # a trajectory that starts outside: said of the trajectory, in rad and deg
        (lambda d: d.update(trajectory={"type": "ramped_sinusoid", "offset": [7.0, 0.0],
                                        "amplitude": [0.1, 0.1], "omega": [1.0, 1.0]},
                            initial={"q0": "start"}),
         "the trajectory starts outside the limits of joint 'joint1': q_d\\(0\\) = 7 rad "
         "\\(401.1 deg\\), limits \\[-6.283, 6.283\\] rad"),
        (lambda d: d["trajectory"].update(type="cubic"), "type 'cubic' is unknown; valid: paper"),
        (lambda d: d.update(sampled={"substeps": 0}), "substeps must be a whole number >= 1"),
        (lambda d: d.update(certify={"margin": 2.0}), "margin must be a fraction"),
        (lambda d: d.update(clip="yes"), "clip must be true or false"),
    ],
)
def test_bad_values_name_the_key_and_the_fix(change, message: str) -> None:
    data = _paper_dict()
    change(data)
    with pytest.raises(bt.InputError, match=message):
        experiment_from_dict(data)


def test_bad_gain_names_the_joint() -> None:
    data = _paper_dict()
    data["gains"]["kp"] = {"joint1": 4.5, "joint2": -1.0}
    # the file (here the dict's default name) and its table come first, as in its other errors
    with pytest.raises(bt.GainError, match="^experiment: \\[gains\\] gain kp \\(joint 'joint2'\\)"):
        experiment_from_dict(data)


def test_trajectory_outside_the_limits_names_joint_and_time() -> None:
    data = _paper_dict()
    data["trajectory"] = {"type": "sinusoid", "center": 0.0, "amplitude": [0.1, 3.0],
                          "omega": [1.0, 5.0]}
    with pytest.raises(bt.TrajectoryError, match="joint 'joint2' exceeds its velocity limit"):
        experiment_from_dict(data)


def test_broken_toml_is_a_config_error(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("duration = = 3\n")
    with pytest.raises(bt.ConfigError, match="not valid TOML"):
        load_experiment(p)
    with pytest.raises(bt.ConfigError, match="no such experiment file"):
        load_experiment(tmp_path / "missing.toml")


def test_toml_round_trip(tmp_path: Path) -> None:
    ex = load_experiment(EXAMPLES / "ur5_waypoints.toml")
    p = tmp_path / "again.toml"
    p.write_text(ex.to_toml("written back"))
    again = load_experiment(p)
    for k in ("kp", "kd", "ke", "kxi", "u"):
        np.testing.assert_allclose(getattr(again.gains, k), getattr(ex.gains, k), rtol=1e-11)
    t = np.linspace(0, 10, 51)
    for a, b in zip(again.trajectory.evaluate_many(t), ex.trajectory.evaluate_many(t)):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(again.initial_state()[0], ex.initial_state()[0], atol=1e-12)
    assert (again.mode, again.rate, again.filter_init) == (ex.mode, ex.rate, ex.filter_init)


def test_dumps_writes_what_tomllib_reads() -> None:
    import tomllib

    data = {"a": 1.5, "b": [1.0, 2e-7], "s": 'x"y', "t": {"k": True, "m": {"j 1": 0.25}}}
    assert tomllib.loads(dumps(data)) == data


def test_spline_from_csv_in_toml(tmp_path: Path) -> None:
    (tmp_path / "wp.csv").write_text("t,joint1,joint2\n0,0,0\n1,0.2,0.1\n2,0,0\n")
    data = _paper_dict()
    data["trajectory"] = {"type": "spline", "csv": "wp.csv"}
    data["initial"] = {"q0": "start"}
    ex = experiment_from_dict(data, base=tmp_path)
    np.testing.assert_allclose(ex.trajectory.evaluate(1.0)[0], [0.2, 0.1], atol=1e-12)


def test_default_experiment_is_certified_with_its_margin() -> None:
    ex = default_experiment("panda")
    assert ex.robot.nv == 7 and ex.mode == "sampled" and ex.rate == 1000.0
    cert = bt.certify(ex.controller(), ex.trajectory, ex.duration, margin=0.1)
    assert cert.certified
    q0, _ = ex.initial_state()
    assert np.all((q0 >= ex.robot.lower) & (q0 <= ex.robot.upper))
    np.testing.assert_allclose(np.abs(q0 - ex.trajectory.evaluate(0.0)[0]), 0.1, atol=1e-12)
    assert set(SCHEMA[""]) >= set(ex.to_dict())


def test_a_start_outside_a_prismatic_stroke_is_given_in_metres(tmp_path) -> None:
    from boundtrack.errors import ConfigError
    from boundtrack.experiment.config import load_experiment

    scara = Path(__file__).resolve().parent / "data" / "scara.urdf"
    path = tmp_path / "scara.toml"
    path.write_text(f"""
[robot]
path = "{scara}"
[trajectory]
type = "sinusoid"
center = [0.0, 0.0, 0.1]
amplitude = [0.1, 0.1, 0.05]
omega = 1.0
[gains]
kp = 5.0
kd = 1.0
[initial]
q0 = [0.0, 0.0, 0.5]
""")
    with pytest.raises(ConfigError) as err:
        load_experiment(path)
    msg = str(err.value)
    assert "q0 of joint 'quill' is 0.5 m, outside its limits [0, 0.2] m" in msg, msg
    assert "radians" not in msg


def test_locking_a_joint_the_file_gives_entries_for_says_what_to_do(tmp_path, capsys) -> None:
    """--lock panda_joint7 on examples/panda.toml (a trajectory of 7 joints) was refused as a
    bare joint count mismatch; the message names the locked joints and the two fixes."""
    from boundtrack.cli.main import main

    code = main(["track", str(EXAMPLES / "panda.toml"), "--lock", "panda_joint7=0",
                 "--out", str(tmp_path / "run.npz"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "the trajectory has 7 joints, robot panda has 6" in err
    assert "panda_joint7 locked" in err and "one entry per joint left" in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_default_experiment_within_limits_is_a_switch():
    """within_limits= is True, False or None; text such as "yes" (truthy, so it was taken for
    True) is refused, naming the three."""
    with pytest.raises(bt.InputError, match=r"within_limits must be True, False or None .* "
                                            r"got 'yes'"):
        bt.default_experiment("direct_drive_2dof", within_limits="yes")
    assert bt.default_experiment("direct_drive_2dof", within_limits=True).within_limits
