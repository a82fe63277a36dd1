"""Robots by name: the catalog of arms, example-robot-data names, meshes, bad models."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.cli.main import main
from boundtrack.model.catalog import ARMS, erd_robots_dir, list_arms, resolve


@pytest.mark.parametrize("name", list(ARMS))
def test_every_catalog_arm_loads_with_limits(name: str) -> None:
    r = bt.load_robot(name)
    assert r.nv == len(r.joint_names) >= 2
    assert np.all(r.effort_limit > 0) and np.all(np.isfinite(r.effort_limit))
    assert np.all(r.friction >= 0)
    q = r.default_posture()
    assert np.all(q >= r.lower) and np.all(q <= r.upper)
    # messages name the URDF by a plain path (example-robot-data's has "../../../share")
    assert ".." not in Path(r.source).parts and Path(r.source).is_file()


def test_panda_fingers_locked_by_default_and_unlockable() -> None:
    r = bt.load_robot("panda")
    assert r.nv == 7 and not any("finger" in j for j in r.joint_names)
    assert set(r.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    # finger2 mimics finger1: with no lock asked, the mimic group is still held, never actuated
    held = bt.load_robot("panda", locked_joints={})
    assert held.nv == 7 and held.locked_joints == r.locked_joints
    opened = bt.load_robot("panda", locked_joints={"panda_finger_joint1": 0.03})
    assert opened.locked_joints["panda_finger_joint2"] == 0.03
    # the reduced model is the full one with the fingers held: same gravity torque on the arm
    import pinocchio as pin

    full = pin.buildModelFromUrdf(r.source)
    assert full.nv == 9
    theta = r.default_posture()
    g7 = pin.computeGeneralizedGravity(r.model, r.data, r.configuration(theta))
    g9 = pin.computeGeneralizedGravity(full, full.createData(), np.r_[theta, 0.0, 0.0])
    np.testing.assert_allclose(g7, g9[:7], atol=1e-12)


def test_panda_home_is_the_srdf_default_posture() -> None:
    r = bt.load_robot("panda")
    np.testing.assert_allclose(r.home, [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4],
                               atol=1e-3)


def test_floating_base_name_is_rejected() -> None:
    with pytest.raises(bt.ModelError, match="floating base"):
        resolve("solo12")


def test_unknown_name_lists_known_arms() -> None:
    with pytest.raises(bt.UnknownNameError) as info:
        resolve("ur55")
    assert "ur5" in str(info.value) and "panda" in str(info.value)


def _two_dof_text() -> str:
    return Path(bt.model_path("direct_drive_2dof")).read_text()


def test_urdf_without_effort_limits_is_rejected_unless_given(tmp_path: Path) -> None:
    text = re.sub(r' effort="[^"]*"', ' effort="0"', _two_dof_text())
    p = tmp_path / "no_effort.urdf"
    p.write_text(text)
    with pytest.raises(bt.ModelError, match="joint1, joint2 have no positive <limit effort>"):
        bt.load_urdf(p)
    r = bt.load_urdf(p, effort_limit=[100.0, 10.0])
    np.testing.assert_array_equal(r.effort_limit, [100.0, 10.0])


def test_floating_joint_urdf_is_rejected(tmp_path: Path) -> None:
    text = _two_dof_text().replace('<joint name="joint1" type="revolute">',
                                   '<joint name="joint1" type="floating">')
    p = tmp_path / "floating.urdf"
    p.write_text(text)
    with pytest.raises(bt.ModelError, match="floating base"):
        bt.load_urdf(p)


def test_model_without_actuated_joint_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(bt.ModelError, match="no actuated joint"):
        bt.load_robot("direct_drive_2dof", locked_joints={"joint1": 0.0, "joint2": 0.0})


def test_locking_an_unknown_joint_names_the_joints() -> None:
    with pytest.raises(bt.ModelError, match="no such joint; joints: .*joint1"):
        bt.load_robot("direct_drive_2dof", locked_joints={"elbow": 0.0})


def test_package_meshes_resolve_for_example_robot_data() -> None:
    r = bt.load_robot("ur5", load_visuals=True)
    assert r.visual_model is not None and r.visual_model.ngeoms > 0
    for g in r.visual_model.geometryObjects:
        assert Path(g.meshPath).is_file(), g.meshPath


def test_relative_mesh_paths_resolve(tmp_path: Path) -> None:
    stl = erd_robots_dir("panda_description") / "panda_description/meshes/collision/link0.stl"
    (tmp_path / "meshes").mkdir()
    shutil.copy(stl, tmp_path / "meshes" / "part.stl")
    text = _two_dof_text().replace(
        '<geometry><box size="0.2 0.2 0.1"/></geometry>',
        '<geometry><mesh filename="meshes/part.stl"/></geometry>',
    )
    p = tmp_path / "arm.urdf"
    p.write_text(text)
    r = bt.load_urdf(p, load_visuals=True)
    paths = [g.meshPath for g in r.visual_model.geometryObjects if g.meshPath]
    assert any(Path(m).resolve() == (tmp_path / "meshes" / "part.stl").resolve() for m in paths)


def test_continuous_joints_use_configuration_difference() -> None:
    r = bt.load_robot("kinova")
    assert r.continuous.sum() == 3 and r.model.nq == r.nv + 3
    i = int(np.flatnonzero(r.continuous)[0])
    theta = r.default_posture()
    theta_d = theta.copy()
    theta[i], theta_d[i] = np.pi - 0.1, -np.pi + 0.1  # 0.2 rad apart across the cut
    e = r.difference(theta, theta_d)
    assert e[i] == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(r.angles(r.configuration(theta)), theta, atol=1e-12)


def test_list_arms_reports_dof_and_limits() -> None:
    infos = {a.name: a for a in list_arms()}
    assert infos["ur5"].dof == 6 and infos["panda"].dof == 7
    np.testing.assert_array_equal(infos["ur5"].effort_limit, [150, 150, 150, 28, 28, 28])


def test_robots_command_lists_arms(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^ur5\s+6\s+150 150 150 28 28 28", out, re.M)
    assert re.search(r"^panda\s+7\s+87 87 87 87 12 12 12", out, re.M)
    assert main(["robots", "panda"]) == 0
    assert "panda_joint4" in capsys.readouterr().out
    assert main(["robots", "nope"]) == 2


def test_a_robot_repr_is_one_line_naming_its_joints_and_limits(tmp_path) -> None:
    """Not Pinocchio's model dump: name, DOF, joints (prismatic ones marked), tau_M, source."""
    import boundtrack as bt

    robot = bt.load_robot("direct_drive_2dof")
    text = repr(robot)
    assert "\n" not in text and "Nb joints" not in text
    assert text.startswith("Robot('direct_drive_2dof', 2 DOF: joint1, joint2; tau_M [120 20] N.m")
    assert text.endswith("direct_drive_2dof.urdf)")


def test_robots_table_keeps_its_columns_apart(capsys: pytest.CaptureFixture[str]) -> None:
    """`robots kinova`: the Jaco's velocity limits have six digits in its URDF (0.628319 rad/s),
    which ran into the tau_M column ("40 N.m0.628319 rad/s"); every row now splits into its
    five cells at gaps of two spaces or more, each column ending where its heading ends."""
    assert main(["robots", "kinova"]) == 0
    lines = capsys.readouterr().out.splitlines()
    head = next(k for k, line in enumerate(lines) if line.strip().startswith("joint"))
    table = lines[head:head + 7]
    ends = [m.end() for m in re.finditer(r"\S+(?: \S+)*", table[0])]
    for line in table:
        cells = re.split(r"\s{2,}", line.strip())
        assert len(cells) == 5, line
        assert [m.end() for m in re.finditer(r"\S+(?: \S+)*", line)][1:] == ends[1:], line
    assert re.split(r"\s{2,}", table[1].strip())[1:3] == ["40 N.m", "0.6283 rad/s"]


def test_a_misspelt_option_of_load_robot_is_named_with_the_closest() -> None:
    """load_robot passes its keywords to load_urdf: one it does not take is refused in
    boundtrack's words, with the option meant, not by Python's TypeError from inside."""
    with pytest.raises(bt.InputError, match=r"^load_robot has no option 'efort_limit'; did you "
                                            r"mean 'effort_limit'\? Its options: effort_limit, "):
        bt.load_robot("ur5", efort_limit=100.0)
    with pytest.raises(bt.InputError, match=r"load_robot has no option 'locked'; did you mean "
                                            r"'locked_joints'\?"):
        bt.load_robot(bt.model_path("direct_drive_2dof"), locked={})
    assert bt.load_robot(bt.model_path("direct_drive_2dof"), name="mine").name == "mine"
