"""The checks written once (boundtrack._checks): per-joint vectors, numbers, table keys, and the
callers that read through them (gains, robots, experiment files, sweeps, simulators)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import boundtrack as bt
from boundtrack._checks import check_keys, check_number, joint_vector
from boundtrack.errors import ConfigError, GainError, InputError, ModelError
from boundtrack.experiment.config import experiment_from_dict
from boundtrack.sweep.perturb import perturbed_robot

JOINTS = ["shoulder", "elbow", "wrist"]
NAN = float("nan")


# -- joint_vector ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "value, want",
    [
        (0.5, [0.5, 0.5, 0.5]),  # a number: every joint
        ([1, 2, 3], [1.0, 2.0, 3.0]),
        ((1.0, 2.0, 3.0), [1.0, 2.0, 3.0]),
        (np.array([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]),
        ({"wrist": 3, "shoulder": 1, "elbow": 2.5}, [1.0, 2.5, 3.0]),  # in joint order
        (np.int64(2), [2.0, 2.0, 2.0]),
    ],
)
def test_a_number_a_sequence_or_a_joint_table(value, want) -> None:
    out = joint_vector(value, JOINTS, "q0", "rad")
    assert out.dtype == float and out.tolist() == want


@pytest.mark.parametrize(
    "value", [True, False, [1.0, True, 0.0], {"shoulder": 0, "elbow": False, "wrist": 0},
              np.array([True, False, True]), np.bool_(True)],
)
def test_booleans_are_not_numbers(value) -> None:
    with pytest.raises(InputError, match=r"^q0: .* is not a number or a list of numbers \[rad\]; "
                                         "true/false are not numbers$"):
        joint_vector(value, JOINTS, "q0", "rad")


@pytest.mark.parametrize("value", ["0.5", [0.0, "1", 2.0], None, [[0.0], {"a": 1}, 0.0]])
def test_text_and_other_objects_are_not_numbers(value) -> None:
    # numpy would read "0.5" as 0.5: text is refused before it gets there
    with pytest.raises(InputError, match=r"is not a number or a list of numbers \[rad\]$"):
        joint_vector(value, JOINTS, "q0", "rad")


def test_unknown_and_missing_joints_are_named() -> None:
    with pytest.raises(InputError) as err:
        joint_vector({"shoulder": 0, "elbw": 0, "wrist": 0}, JOINTS, "v0", "rad/s")
    assert str(err.value) == ("v0: unknown joint(s) elbw; joints: shoulder, elbow, wrist; "
                              "did you mean 'elbow'?")
    with pytest.raises(InputError) as err:
        joint_vector({"shoulder": 0}, JOINTS, "v0", "rad/s")
    assert str(err.value) == "v0: no value for joint(s) elbow, wrist [rad/s]"


@pytest.mark.parametrize("bad, shown", [(NAN, "nan"), (math.inf, "inf"), (-math.inf, "-inf")])
def test_a_non_finite_value_names_its_joint(bad, shown) -> None:
    with pytest.raises(InputError) as err:
        joint_vector([0.0, 0.1, bad], JOINTS, "q0", "rad")
    assert str(err.value) == f"q0 of joint 'wrist' is {shown} rad; it must be a finite number"
    with pytest.raises(InputError, match="q0 of joint 'elbow' is nan rad"):
        joint_vector({"shoulder": 0, "elbow": NAN, "wrist": 0}, JOINTS, "q0", "rad")


def test_a_wrong_length_lists_the_joints() -> None:
    with pytest.raises(InputError) as err:
        joint_vector([1.0, 2.0], JOINTS, "kp", "N.m")
    assert str(err.value) == "kp: has 2 values but the robot has 3 joints (shoulder, elbow, wrist)"


@pytest.mark.parametrize("value", [[4.5], (4.5,), np.array([4.5])])
def test_a_one_element_list_is_a_wrong_length_not_a_number(value) -> None:
    """kp = [4.5] on a 3-joint arm is a list missing two joints, not 4.5 on every joint (a
    number is); on a 1-joint arm it is that joint's value."""
    with pytest.raises(InputError, match="kp: has 1 values but the robot has 3 joints"):
        joint_vector(value, JOINTS, "kp", "N.m")
    assert joint_vector(value, ["slide"], "kp", "N").tolist() == [4.5]


def test_bounds_name_the_joint_and_the_bound() -> None:
    assert joint_vector([0, 1, 2], JOINTS, "f_v", "N.m.s/rad", lower=0.0).tolist() == [0, 1, 2]
    with pytest.raises(InputError,
                       match=r"^f_v of joint 'shoulder' is 0 N.m.s/rad; it must be > 0$"):
        joint_vector([0, 1, 2], JOINTS, "f_v", "N.m.s/rad", lower=0.0, strict=True)
    with pytest.raises(ModelError, match=r"^err of moving link 'elbow' is -1\.5; it must be > -1 "
                                         r"\(a ratio\)$"):
        joint_vector([0, -1.5, 0], JOINTS, "err", "", lower=-1.0, strict=True, error=ModelError,
                     noun="moving link", why=" (a ratio)")


def test_unnamed_joints_take_numbers_and_lists_only() -> None:
    assert joint_vector(1.0, 2, "q0", "rad").tolist() == [1.0, 1.0]
    with pytest.raises(InputError, match="q0 of joint 2 is nan rad"):
        joint_vector([0.0, NAN], 2, "q0", "rad")
    with pytest.raises(InputError, match="these joints have no names"):
        joint_vector({"joint1": 0.0, "joint2": 0.0}, 2, "q0", "rad")


def test_an_error_function_builds_its_own_message() -> None:
    seen = []

    def error(problem: str, joint: str | None) -> Exception:
        seen.append((problem, joint))
        return ConfigError("custom")

    with pytest.raises(ConfigError, match="custom"):
        joint_vector([1.0, NAN, 0.0], JOINTS, "ignored", "N.m", error=error)
    assert seen == [("is nan N.m; it must be a finite number", "elbow")]


# -- the callers keep their error class and prefix -------------------------------------------------


def test_gains_refuse_booleans_and_name_a_nan_joint(arm2: bt.Robot) -> None:
    with pytest.raises(GainError, match="^gain kd: True is not a number"):
        bt.Gains.for_robot(arm2, kp=1.0, kd=True)
    with pytest.raises(GainError, match=r"^gain u \(joint 'joint2'\): filter gain U is nan 1/s; "
                                        "it must be a finite number$"):
        bt.Gains.for_robot(arm2, kp=1.0, kd=1.0, u={"joint1": 500, "joint2": NAN})
    g = bt.Gains.for_robot(arm2, kp={"joint2": 4.0, "joint1": 4.5}, kd=[1.5, 0.5])
    assert g.kp.tolist() == [4.5, 4.0]


def _experiment(**initial: object) -> dict:
    return {
        "duration": 1.0,
        "robot": {"name": "direct_drive_2dof"},
        "trajectory": {"type": "paper"},
        "gains": {"kp": [4.5, 4.0], "kd": [1.5, 0.5]},
        "initial": initial,
    }


def test_experiment_files_refuse_q0_true() -> None:
    # q0 = true once became [1, 1] rad
    with pytest.raises(ConfigError, match=r"^exp.toml: \[initial\] q0: True is not a number .*"
                                          "true/false are not numbers$"):
        experiment_from_dict(_experiment(q0=True), where="exp.toml")
    with pytest.raises(ConfigError, match=r"\[initial\] v0: \[0.0, False\] is not a number"):
        experiment_from_dict(_experiment(v0=[0.0, False]), where="exp.toml")
    with pytest.raises(ConfigError, match=r"^exp.toml: duration \[s\] must be a number, got True$"):
        experiment_from_dict({**_experiment(), "duration": True}, where="exp.toml")


def test_experiment_files_take_a_joint_table_and_name_unknown_joints() -> None:
    ex = experiment_from_dict(_experiment(q0={"joint2": 0.25, "joint1": -0.5}))
    np.testing.assert_array_equal(ex.initial_state()[0], [-0.5, 0.25])
    with pytest.raises(ConfigError, match=r"\[initial\] offset: unknown joint\(s\) joint3; "
                                          "joints: joint1, joint2"):
        experiment_from_dict(_experiment(offset={"joint1": 0.0, "joint2": 0.0, "joint3": 0.1}))
    with pytest.raises(ConfigError, match=r"\[initial\] v0 of joint 'joint1' is nan rad/s"):
        experiment_from_dict(_experiment(v0={"joint1": NAN, "joint2": 0.0}))


def test_robots_and_simulators_refuse_booleans(arm2: bt.Robot, paper_gains: bt.Gains) -> None:
    with pytest.raises(ModelError, match=r"^effort limit tau_M: True is not a number"):
        bt.load_robot("direct_drive_2dof", effort_limit=True)
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    with pytest.raises(InputError, match="^q0: True is not a number"):
        bt.simulate_sampled(ctrl, bt.paper_trajectory(), 0.01, q0=True)
    with pytest.raises(InputError, match=r"^duration \[s\] must be a number, got True$"):
        bt.simulate_sampled(ctrl, bt.paper_trajectory(), True)


def test_perturbations_take_a_table_per_joint_and_name_the_link(arm2: bt.Robot) -> None:
    by_table = perturbed_robot(arm2, friction_error={"joint2": -0.5, "joint1": 0.1})
    np.testing.assert_array_equal(by_table.friction, arm2.friction * [1.1, 0.5])
    with pytest.raises(ConfigError, match="^mass_error of moving link 'link2' is -1; it must be "
                                          r"> -1 \(-100 %\)"):
        perturbed_robot(arm2, mass_error=[0.0, -1.0])
    with pytest.raises(ConfigError, match=r"^inertia_error: has 3 values but the robot has 2 "
                                          r"moving links \(link1, link2\)$"):
        perturbed_robot(arm2, inertia_error=[0.0, 0.1, 0.2])


# -- check_number ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "value, kwargs, message",
    [
        (True, {}, "rate [Hz] must be a number, got True"),
        ("10", {}, "rate [Hz] must be a number, got '10'"),
        (NAN, {}, "rate [Hz] must be a finite number, got nan"),
        (math.inf, {"lower": 0.0, "strict": True}, "rate [Hz] must be a positive finite number, "
                                                   "got inf"),
        (0, {"lower": 0.0, "strict": True}, "rate [Hz] must be a positive finite number, got 0"),
        (-1.0, {"lower": 0.0}, "rate [Hz] must be a finite number >= 0, got -1.0"),
        (2.5, {"lower": 1.0, "integer": True}, "rate [Hz] must be a whole number >= 1, got 2.5"),
        (5.0, {"lower": 0.0, "upper": 4.0}, "rate [Hz] must be a finite number >= 0 and <= 4, "
                                            "got 5.0"),
    ],
)
def test_check_number_refuses_with_the_unit_and_the_range(value, kwargs, message) -> None:
    with pytest.raises(InputError) as err:
        check_number(value, "rate", "Hz", **kwargs)
    assert str(err.value) == message


def test_check_number_returns_a_float() -> None:
    assert check_number(3, "n", integer=True, lower=1) == 3.0
    assert check_number(np.float32(0.5), "x", "s", lower=0.0, strict=True) == 0.5
    assert check_number(np.array(2.0), "x") == 2.0


# -- check_keys ------------------------------------------------------------------------------------


def test_check_keys_suggests_the_closest_valid_key() -> None:
    valid = ("duration", "controller", "mode")
    check_keys({"mode": 1, "duration": 2}, valid, "exp.toml")
    with pytest.raises(ConfigError) as err:
        check_keys({"durration": 1}, valid, "exp.toml", section="", error=ConfigError)
    assert str(err.value) == ("exp.toml: unknown key 'durration' in the top level; did you mean "
                              "'duration'? valid keys: duration, controller, mode")
    with pytest.raises(InputError) as err:
        check_keys({"mdoe": 1, "zzz": 2, "controler": 3}, valid, "s.toml [setup]")
    assert str(err.value) == ("s.toml [setup]: unknown keys 'mdoe', 'zzz', 'controler'; did you "
                              "mean 'mode' for 'mdoe', 'controller' for 'controler'? valid keys: "
                              "duration, controller, mode")
    with pytest.raises(InputError, match=r"^x: unknown parameter 'a' in \[t\]; valid parameters: "
                                         r"\(none\)$"):
        check_keys({"a": 1}, (), "x", section="t", noun="parameter")
