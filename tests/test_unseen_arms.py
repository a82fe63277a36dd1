"""Arms and URDFs of kinds not tried before: each is refused with a message whose fix works, or
loads and certifies soundly (checked against Pinocchio's RNEA on a model built from the file
itself, never against boundtrack's own bound code)."""

from __future__ import annotations

from pathlib import Path

import pytest

import boundtrack as bt
from boundtrack.cli.main import main
from test_user_urdfs import joint, link, write


def test_an_arm_whose_joints_are_one_mimic_group_says_to_remove_the_mimic(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """j2 mimics j1: the group is held, no joint is left. The message told the user to leave a
    joint out of locked_joints although nothing was locked; it now names the mimic relation and
    the fix, which loads."""
    path = write(tmp_path, "coupled", '<link name="base"/>', link("a"), link("b"),
                 joint("j1", "revolute", "base", "a", axis="0 0 1"),
                 joint("j2", "revolute", "a", "b", extra='<mimic joint="j1" multiplier="0.5"/>'))
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path)
    msg = str(info.value)
    assert "'j2' mimics 'j1'" in msg and "remove the <mimic> element of 'j2'" in msg, msg
    assert "locked_joints" not in msg and "\n" not in msg
    assert main(["certify", "--robot", str(path)]) == 2
    err = capsys.readouterr().err
    assert "'j2' mimics 'j1'" in err and "Traceback" not in err
    path.write_text(path.read_text().replace('<mimic joint="j1" multiplier="0.5"/>', ""))
    assert bt.load_urdf(path).joint_names == ["j1", "j2"]


def test_locks_and_a_mimic_group_that_hold_every_joint_name_both_fixes(tmp_path: Path) -> None:
    path = write(tmp_path, "coupled3", '<link name="base"/>', link("a"), link("b"), link("c"),
                 joint("j0", "revolute", "base", "a", axis="0 0 1"),
                 joint("j1", "revolute", "a", "b"),
                 joint("j2", "revolute", "b", "c", extra='<mimic joint="j1"/>'))
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path, locked_joints={"j0": 0.2})
    msg = str(info.value)
    assert "'j2' mimics 'j1'" in msg and "leave 'j0' out of locked_joints" in msg, msg
    assert bt.load_urdf(path).joint_names == ["j0"]


@pytest.mark.parametrize("limit", ["", '<limit effort="100" velocity="1"/>'])
def test_a_slider_without_its_range_is_not_told_to_turn_continuous(
        tmp_path: Path, limit: str) -> None:
    """A prismatic joint without <limit> (or without lower= and upper=) was told to 'make the
    joint continuous', which turns it into a revolute joint: only a revolute joint is."""
    slide = joint("slide", "prismatic", "base", "a", axis="0 0 1", limit=limit)
    path = write(tmp_path, "slider", '<link name="base"/>', link("a"), slide)
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path)
    msg = str(info.value)
    assert "joint 'slide'" in msg and "[m" in msg and "continuous" not in msg, msg
    turn = joint("turn", "revolute", "base", "a", limit=limit)
    with pytest.raises(bt.ModelError, match="or make the joint continuous"):
        bt.load_urdf(write(tmp_path, "pendulum", '<link name="base"/>', link("a"), turn))


def test_a_missing_effort_limit_names_the_option_that_gives_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A continuous joint without <limit> and a slider with effort="0": the message named only
    Python's effort_limit= and said [N.m] for a force. It now gives the command-line option as
    pairs for the joints at fault, in their unit, and that option runs."""
    path = write(tmp_path, "no_effort", '<link name="base"/>', link("a"), link("b"),
                 joint("spin", "continuous", "base", "a", axis="0 0 1", limit=""),
                 joint("lift", "prismatic", "a", "b", axis="0 0 1",
                       limit='<limit lower="0" upper="0.2" effort="0" velocity="0.5"/>'))
    assert main(["certify", "--robot", str(path)]) == 2
    err = capsys.readouterr().err
    assert "joint(s) spin, lift have no positive <limit effort> [N.m or N]" in err, err
    assert "--effort-limit spin=TAU,lift=TAU" in err and "Traceback" not in err
    slider = write(tmp_path, "slider", '<link name="base"/>', link("a"),
                   joint("lift", "prismatic", "base", "a", axis="0 0 1",
                         limit='<limit lower="0" upper="0.2" effort="0" velocity="0.5"/>'))
    with pytest.raises(bt.ModelError, match=r"lift have no positive <limit effort> \[N\];"):
        bt.load_urdf(slider)
    assert main(["certify", "--robot", str(path), "--effort-limit", "spin=20,lift=100"]) == 0
    capsys.readouterr()


def test_a_floating_base_name_gives_the_file_that_loads_with_its_base_fixed() -> None:
    """example-robot-data's legged robots were refused by name with the list of known arms and
    no way on: the message now gives the path of the URDF, which loads with its root link fixed
    (a leg is then an arm on a fixed stand); a robot with no moving joint is told so."""
    with pytest.raises(bt.ModelError) as info:
        bt.load_robot("solo12")
    msg = str(info.value)
    assert "floating base" in msg and "12 joints" in msg, msg
    path = msg.split("--robot ")[1].split(" (add --lock")[0]
    assert path.endswith("solo12.urdf")
    others = [f"{leg}_{j}" for leg in ("FR", "HL", "HR") for j in ("HAA", "HFE", "KFE")]
    leg = bt.load_robot(path, locked_joints=dict.fromkeys(others, 0.0))
    assert leg.joint_names == ["FL_HAA", "FL_HFE", "FL_KFE"]
    with pytest.raises(bt.ModelError, match="'iris' has a floating base.*no joint that moves"):
        bt.load_robot("iris")


def test_an_axis_too_large_to_normalize_is_named_by_its_line_with_the_unit_vector(
        tmp_path: Path) -> None:
    """<axis xyz="1e200 1e200 0">: Pinocchio's normalization overflows to a zero axis, which
    was reported as 'its axis has norm 0', without the line. The direction given is fine, so
    the message now says it is too large and gives the unit vector, which loads."""
    turn = joint("turn", "revolute", "base", "a", axis="1e200 1e200 0")
    path = write(tmp_path, "big_axis", '<link name="base"/>', link("a"), turn)
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path)
    msg = str(info.value)
    assert "joint 'turn' (line 5)" in msg and "too large to normalize" in msg, msg
    unit = msg.split("give it as a unit vector, ")[1].strip('"')
    assert unit == "0.707107 0.707107 0"
    path.write_text(path.read_text().replace("1e200 1e200 0", unit))
    assert bt.load_urdf(path).nv == 1


def test_locking_a_fixed_or_misspelt_joint_says_which_it_is(tmp_path: Path) -> None:
    """--lock tool=0 on a fixed joint was told 'no such joint' although the URDF has it; a
    misspelt name got no suggestion. Now a fixed joint is named as fixed (nothing to lock) and a
    near miss gets the joint meant."""
    path = write(tmp_path, "tooled", '<link name="base"/>', link("a"), link("b"), link("tool"),
                 joint("shoulder", "revolute", "base", "a", axis="0 0 1"),
                 joint("elbow", "revolute", "a", "b"),
                 joint("flange", "fixed", "b", "tool", limit=""))
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path, locked_joints={"flange": 0.0})
    assert "'flange': it is a fixed joint in the URDF" in str(info.value), info.value
    assert "no such joint" not in str(info.value)
    with pytest.raises(bt.ModelError, match="'elbw': no such joint; joints: shoulder, elbow; "
                                            "did you mean 'elbow'"):
        bt.load_urdf(path, locked_joints={"elbw": 0.0})
