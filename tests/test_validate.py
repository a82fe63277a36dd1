"""Model validation: every impossible or malformed robot description is rejected by name.

Each case mutates the shipped 2-DOF URDF in one way and checks the message names the link or joint
at fault and says what is wrong (docs/bad_inputs.md lists these cases with what the user sees).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.model.load import robot_from_model
from boundtrack.model.validate import build_model, validate_model, validate_urdf_file

SHIPPED = bt.model_path("direct_drive_2dof")


def _tree() -> ET.ElementTree:
    return ET.parse(SHIPPED)


def _joint(root: ET.Element, name: str) -> ET.Element:
    return next(j for j in root.findall("joint") if j.get("name") == name)


def _link(root: ET.Element, name: str) -> ET.Element:
    return next(j for j in root.findall("link") if j.get("name") == name)


def _set(path: str, **attrs: str) -> Callable[[ET.Element], None]:
    """A mutation setting attributes of the element at ``path`` ("joint:joint2/limit")."""

    def mutate(root: ET.Element) -> None:
        kind, _, rest = path.partition(":")
        name, _, sub = rest.partition("/")
        elem = _joint(root, name) if kind == "joint" else _link(root, name)
        for part in filter(None, sub.split("/")):
            elem = elem.find(part)  # type: ignore[assignment]
        for k, v in attrs.items():
            if v is None:
                elem.attrib.pop(k, None)
            else:
                elem.set(k, v)

    return mutate


def _remove(path: str) -> Callable[[ET.Element], None]:
    """A mutation removing the child element at ``path`` ("joint:joint2/limit")."""

    def mutate(root: ET.Element) -> None:
        kind, _, rest = path.partition(":")
        name, _, sub = rest.partition("/")
        elem = _joint(root, name) if kind == "joint" else _link(root, name)
        parts = sub.split("/")
        for part in parts[:-1]:
            elem = elem.find(part)  # type: ignore[assignment]
        elem.remove(elem.find(parts[-1]))  # type: ignore[arg-type]

    return mutate


def _append(xml: str) -> Callable[[ET.Element], None]:
    def mutate(root: ET.Element) -> None:
        root.append(ET.fromstring(xml))

    return mutate


def _append_to(link: str, xml: str) -> Callable[[ET.Element], None]:
    def mutate(root: ET.Element) -> None:
        _link(root, link).append(ET.fromstring(xml))

    return mutate


def _write(tmp_path: Path, mutate: Callable[[ET.Element], None], name: str = "arm.urdf") -> Path:
    tree = _tree()
    mutate(tree.getroot())
    path = tmp_path / name
    tree.write(path)
    return path


_ZERO_INERTIA = dict(ixx="0", iyy="0", izz="0")

#: id -> (mutation, substrings the message must contain)
BAD_URDFS: dict[str, tuple[Callable[[ET.Element], None], tuple[str, ...]]] = {
    "negative_mass": (_set("link:link2/inertial/mass", value="-2"), ("link 'link2'", "negative")),
    "negative_mass_of_the_root": (
        _append_to("base_link", '<inertial><mass value="-3"/><inertia ixx="1" ixy="0" ixz="0" '
                   'iyy="1" iyz="0" izz="1"/></inertial>'),
        ("link 'base_link'", "mass -3 kg is negative"),
    ),
    "two_inertials": (
        _append_to("link2", '<inertial><mass value="20"/><inertia ixx="1" ixy="0" ixz="0" '
                   'iyy="1" iyz="0" izz="1"/></inertial>'),
        ("link 'link2'", "2 <inertial> elements", "reads the first (mass 2.0 kg)", "merge"),
    ),
    "nan_mass": (_set("link:link2/inertial/mass", value="nan"), ("link 'link2'", "not finite")),
    "text_mass": (_set("link:link2/inertial/mass", value="two"), ("link 'link2'", "not a number")),
    "no_mass": (_remove("link:link2/inertial/mass"), ("link 'link2'", "no <mass")),
    "no_inertia": (_remove("link:link2/inertial/inertia"), ("link 'link2'", "no <inertia")),
    "zero_mass_with_inertia": (
        _set("link:link2/inertial/mass", value="0"),
        ("link 'link2'", "mass 0 kg with a non-zero rotational inertia"),
    ),
    "inertia_not_positive": (
        _set("link:link2/inertial/inertia", izz="-0.01"),
        ("link 'link2'", "not positive semi-definite"),
    ),
    "inertia_off_diagonal_too_large": (
        _set("link:link1/inertial/inertia", ixy="2.0"),
        ("link 'link1'", "not positive semi-definite"),
    ),
    "inertia_triangle_inequality": (
        _set("link:link2/inertial/inertia", ixx="0.01", iyy="0.01", izz="0.5"),
        ("link 'link2'", "triangle inequality"),
    ),
    "inertia_infinite": (
        _set("link:link2/inertial/inertia", izz="inf"),
        ("link 'link2'", "<inertia izz>", "not finite"),
    ),
    "inertial_origin_nan": (
        _set("link:link2/inertial/origin", xyz="0 0 nan"),
        ("link 'link2'", "<inertial><origin xyz>", "not finite"),
    ),
    "zero_axis": (_set("joint:joint2/axis", xyz="0 0 0"), ("joint 'joint2'", "zero vector")),
    "axis_two_numbers": (_set("joint:joint2/axis", xyz="0 1"), ("joint 'joint2'", "expected 3")),
    "axis_nan": (_set("joint:joint1/axis", xyz="0 nan 0"), ("joint 'joint1'", "not finite")),
    "lower_above_upper": (
        _set("joint:joint2/limit", lower="1", upper="-1"),
        ("joint 'joint2'", "lower limit 1 > upper limit -1", "swap"),
    ),
    "empty_range": (
        _set("joint:joint2/limit", lower="0.5", upper="0.5"),
        ("joint 'joint2'", "cannot move"),
    ),
    "no_lower_upper": (
        _set("joint:joint2/limit", lower=None, upper=None),
        ("joint 'joint2'", "[0, 0]", "cannot move"),
    ),
    "negative_effort": (_set("joint:joint2/limit", effort="-20"), ("joint 'joint2'", "negative")),
    "effort_missing": (_set("joint:joint2/limit", effort=None), ("joint 'joint2'", "no effort=")),
    "effort_nan": (_set("joint:joint2/limit", effort="nan"), ("joint 'joint2'", "not finite")),
    "zero_effort": (
        _set("joint:joint2/limit", effort="0"),
        ("joint2", "no positive <limit effort>"),
    ),
    "huge_damping": (
        _set("joint:joint2/dynamics", damping="1e308"),
        ("not finite at the velocity and effort limits", "friction"),
    ),
    "huge_mass": (_set("link:link2/inertial/mass", value="1e308"),
                  ("link 'link2'", "mass 1e+308 kg is beyond 1e+06 kg", "unit")),
    # a 1e300 kg link gave finite dynamics, then overflow warnings and 1e300 N.m bounds
    "mass_beyond_any_arm": (_set("link:link2/inertial/mass", value="1e300"),
                            ("link 'link2' (line ", "beyond 1e+06 kg")),
    "centre_of_mass_beyond_any_arm": (
        _set("link:link2/inertial/origin", xyz="0 0 -1e100"),
        ("link 'link2' (line ", "centre of mass", "1e+100 m away, beyond 10000 m"),
    ),
    "joint_beyond_any_arm": (
        _set("joint:joint2/origin", xyz="0 0 -1e100"),
        ("joint 'joint2' (line ", "on link 'link1'", "beyond 10000 m"),
    ),
    "tiny_mass_with_inertia": (
        _set("link:link2/inertial/mass", value="1e-300"),
        ("link 'link2'", "radius of gyration"),
    ),
    "velocity_missing": (_set("joint:joint1/limit", velocity=None), ("joint 'joint1'", "velocity")),
    "negative_velocity": (
        _set("joint:joint1/limit", velocity="-10"),
        ("joint 'joint1'", "negative"),
    ),
    "no_limit_on_revolute": (
        _remove("joint:joint2/limit"),
        ("joint 'joint2'", "revolute joint needs <limit"),
    ),
    "negative_damping": (
        _set("joint:joint2/dynamics", damping="-0.2"),
        ("joint 'joint2'", "damping", ">= 0"),
    ),
    "text_damping": (_set("joint:joint2/dynamics", damping="abc"), ("joint 'joint2'", "damping")),
    "joint_origin_nan": (
        _set("joint:joint2/origin", xyz="0 0 nan"),
        ("joint 'joint2'", "<origin xyz>", "not finite"),
    ),
    "unknown_joint_type": (_set("joint:joint1", type="hinge"), ("joint 'joint1'", "'hinge'")),
    "missing_joint_type": (_set("joint:joint1", type=None), ("joint 'joint1'", "no type=")),
    "undefined_child_link": (
        _set("joint:tool_joint/child", link="nowhere"),
        ("joint 'tool_joint'", "'nowhere' is not defined"),
    ),
    "no_parent": (_remove("joint:joint2/parent"), ("joint 'joint2'", "no <parent")),
    "duplicate_link": (_append('<link name="tool"/>'), ("link 'tool'", "unique")),
    "duplicate_joint": (
        _append('<joint name="joint2" type="fixed"><parent link="tool"/><child link="x"/></joint>'),
        ("joint 'joint2'", "unique"),
    ),
    "closed_chain": (
        _append(
            '<joint name="loop" type="fixed"><parent link="tool"/><child link="link1"/></joint>'
        ),
        ("joint 'loop'", "already the child of joint 'joint1'", "tree"),
    ),
    "two_roots": (_append('<link name="orphan"/>'), ("2 root links", "'orphan'")),
    "mimic_unknown_joint": (
        lambda root: [
            _append('<link name="l3"/>')(root),
            _append(
                '<joint name="j3" type="revolute"><parent link="tool"/><child link="l3"/>'
                '<limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="nope"/>'
                "</joint>"
            )(root),
        ],
        ("joint 'j3'", "<mimic joint='nope'>"),
    ),
    # a leaf link with neither mass nor inertia: the mass matrix is singular
    "massless_leaf": (
        lambda root: [
            _set("link:link2/inertial/mass", value="0")(root),
            _set("link:link2/inertial/inertia", **_ZERO_INERTIA)(root),
        ],
        ("joint 'joint2' moves no mass or inertia", "singular"),
    ),
    "floating_joint": (_set("joint:joint1", type="floating"), ("joint1", "floating base")),
    "planar_joint": (_set("joint:joint1", type="planar"), ("joint1", "1-DOF joints")),
    "no_moving_joint": (
        lambda root: [j.set("type", "fixed") for j in root.findall("joint")],
        ("no actuated joint: every joint is fixed", 'give the joints that move type="revolute"'),
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_is_rejected(tmp_path, capfd, case):
    mutate, expected = BAD_URDFS[case]
    path = _write(tmp_path, mutate)
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path)
    msg = str(info.value)
    for text in expected:
        assert text in msg, f"{text!r} not in {msg!r}"
    assert str(path) in msg or "joint" in msg  # names the file or the element
    assert info.value.exit_status == 2
    assert capfd.readouterr().err == ""  # nothing from the C++ parser reaches the terminal


def test_each_problem_on_its_own_line(tmp_path):
    def two_defects(root):
        _set("link:link2/inertial/mass", value="-1")(root)
        _set("joint:joint1/limit", lower="2", upper="1")(root)

    with pytest.raises(bt.ModelError) as info:
        validate_urdf_file(_write(tmp_path, two_defects))
    lines = sorted(str(info.value).splitlines())
    assert len(lines) == 2
    assert "joint 'joint1'" in lines[0] and "swap" in lines[0]
    assert "link 'link2'" in lines[1] and "negative" in lines[1]
    # each line is self-contained: file and line number in the file
    assert all(line.startswith(str(tmp_path / "arm.urdf")) and "(line " in line for line in lines)


def test_the_line_number_points_at_the_element(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(SHIPPED.read_text().replace('<mass value="2.0"/>', '<mass value="-2"/>'))
    with pytest.raises(bt.ModelError) as info:
        validate_urdf_file(path)
    line = int(str(info.value).split("(line ")[1].split(")")[0])
    assert '<link name="link2">' in path.read_text().splitlines()[line - 1]


@pytest.mark.parametrize(
    "text, expected",
    [
        ("", "broken XML at line 1"),
        ("<robot name='x'><link name='a'></robot>", "broken XML at line 1"),
        ("\x00\x01 not xml", "broken XML"),
        ("<sdf version='1.6'/>", "the root element is <sdf>, a URDF needs <robot>"),
        ("<robot name='x'/>", "the <robot> has no <link>"),
        ("<robot name='x'><link name='a'/></robot>", "it has no <joint>; add the arm's joints"),
    ],
    ids=["empty", "mismatched_tag", "binary", "not_urdf", "no_links", "no_joints"],
)
def test_broken_files(tmp_path, text, expected):
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(bt.ModelError, match="bad.urdf") as info:
        bt.load_urdf(path)
    assert expected in str(info.value)


def test_truncated_file_names_the_line(tmp_path):
    text = SHIPPED.read_text()
    path = tmp_path / "cut.urdf"
    path.write_text(text[: len(text) // 2])
    with pytest.raises(bt.ModelError, match=r"broken XML at line \d+, column \d+"):
        bt.load_urdf(path)


def test_files_not_in_utf8_are_refused_by_name_unless_only_comments_differ(tmp_path, capfd):
    """Pinocchio reads bytes as UTF-8 whatever the declaration says: a Latin-1 joint name ended
    in a UnicodeDecodeError (exit 3), a UTF-16 file in the parser's bare error code."""
    text = SHIPPED.read_text().replace('<?xml version="1.0"?>',
                                       '<?xml version="1.0" encoding="ISO-8859-1"?>')
    latin1 = tmp_path / "latin1.urdf"
    latin1.write_bytes(text.replace('"joint2"', '"gelenk_\xe92"').encode("latin-1"))
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(latin1)
    msg = str(info.value)
    assert "joint 'gelenk_\xe92' (line " in msg and "save the file as UTF-8" in msg
    utf16 = tmp_path / "utf16.urdf"
    utf16.write_bytes(text.replace("ISO-8859-1", "UTF-16").encode("utf-16"))
    with pytest.raises(bt.ModelError, match="UTF-16 or UTF-32 text; .* save the file as UTF-8"):
        bt.load_urdf(utf16)
    # non-ASCII bytes in a comment do not reach Pinocchio's names: the file loads as it is
    comment = tmp_path / "comment.urdf"
    comment.write_bytes(text.replace("<robot ", "<!-- f\xfcr -->\n<robot ").encode("latin-1"))
    assert bt.load_urdf(comment).joint_names == ["joint1", "joint2"]
    assert capfd.readouterr().err == ""


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(bt.ModelError, match="no such file"):
        bt.load_urdf(tmp_path / "nope.urdf")
    with pytest.raises(bt.ModelError, match="is a folder"):
        bt.load_urdf(tmp_path)


def test_unreadable_file(tmp_path, monkeypatch):
    path = tmp_path / "locked.urdf"
    path.write_text(SHIPPED.read_text())

    def refuse(self):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_bytes", refuse)  # as for chmod 0 (root reads anyway)
    with pytest.raises(bt.ModelError, match="locked.urdf: cannot be read .Permission denied"):
        bt.load_urdf(path)


def test_parser_notes_become_one_error(tmp_path, capfd):
    """urdfdom drops a malformed <material> with notes on stderr and returns a model anyway."""
    path = _write(tmp_path, lambda root: root.find("material/color").set("rgba", "red"))
    with pytest.raises(bt.ModelError, match="malformed color") as info:
        bt.load_urdf(path)
    assert "skip over" in str(info.value)
    assert capfd.readouterr().err == ""


def test_build_model_reports_the_parser_reason(tmp_path, capfd):
    """Pinocchio's own rejection keeps urdfdom's reason (it names the joint)."""
    path = _write(tmp_path, _remove("joint:joint2/limit"))
    with pytest.raises(bt.ModelError, match=r"joint2.*does not specify limits"):
        build_model(path)
    assert capfd.readouterr().err == ""


# ----------------------------------------------------------------------------------------------
# What must still load


def test_massless_frames_and_root_inertia_are_accepted(tmp_path):
    """A massless frame (mass 0, inertia 0) on a fixed joint is fine, and so is any inertia of the
    root link: it never moves, so it never enters M(q)."""

    def mutate(root):
        _link(root, "tool").append(
            ET.fromstring(
                '<inertial><mass value="0"/>'
                '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'
            )
        )
        _link(root, "base_link").append(
            ET.fromstring(
                '<inertial><mass value="1e-6"/>'
                '<inertia ixx="1e-6" ixy="1e-6" ixz="1e-6" iyy="1e-6" iyz="1e-6" izz="1e-6"/>'
                "</inertial>"
            )
        )

    robot = bt.load_urdf(_write(tmp_path, mutate))
    assert robot.nv == 2


@pytest.mark.parametrize(
    "inertia",
    [
        dict(ixx="0.09", iyy="0.09", izz="0"),  # slender rod: on the triangle boundary
        dict(ixx="0.0033333", iyy="0.0033333", izz="0.0066667"),  # thin disc, printed rounded
    ],
    ids=["rod", "rounded_disc"],
)
def test_inertias_on_the_triangle_boundary_are_accepted(tmp_path, inertia):
    robot = bt.load_urdf(_write(tmp_path, _set("link:link2/inertial/inertia", **inertia)))
    assert robot.nv == 2


def test_effort_override_rescues_a_zero_effort(tmp_path):
    path = _write(tmp_path, _set("joint:joint2/limit", effort="0"))
    robot = bt.load_urdf(path, effort_limit=[120.0, 20.0])
    np.testing.assert_array_equal(robot.effort_limit, [120.0, 20.0])


def _erd(subpath: str) -> Path:
    example_robot_data = pytest.importorskip("example_robot_data")
    root = Path(example_robot_data.getModelPath(subpath))
    return root / subpath.lstrip("/")


KNOWN_ARMS = {
    "ur3": ("ur_description/urdf/ur3_robot.urdf", {}),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", {}),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", {}),
    "panda": (
        "panda_description/urdf/panda.urdf",
        {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
    ),
    "kinova": ("kinova_description/robots/kinova.urdf", {}),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", {}),
    "z1": ("z1_description/urdf/z1.urdf", {}),
    "so100": ("so_arm_description/urdf/so100.urdf", {}),
}


@pytest.mark.parametrize("arm", sorted(KNOWN_ARMS))
def test_real_arms_pass_validation(arm, capfd):
    """No false alarm on the fixed-base arms of example-robot-data."""
    sub, locked = KNOWN_ARMS[arm]
    robot = bt.load_urdf(_erd(sub), locked_joints=locked)
    assert robot.nv >= 5
    assert capfd.readouterr().err == ""


def test_panda_fingers_unlocked_also_load():
    """Prismatic finger joints have a unit (linear) axis: no false zero-axis alarm. (load_urdf
    holds the mimic fingers; the model with both fingers free is checked here.)"""
    import pinocchio as pin

    from boundtrack.model.load import robot_from_model
    from boundtrack.model.validate import validate_model

    path = _erd("panda_description/urdf/panda.urdf")
    robot = robot_from_model(pin.buildModelFromUrdf(str(path)), name="panda", source=str(path),
                             validate=validate_model)
    assert robot.nv == 9


# ----------------------------------------------------------------------------------------------
# Models built in Python (robot_from_model), checked by validate_model


def _two_link(
    axis2=(0.0, 1.0, 0.0), m2=2.0, inertia2=None, com2=(0.0, 0.0, -0.1), axis1_joint=None
) -> pin.Model:
    model = pin.Model()
    j1 = model.addJoint(0, axis1_joint or pin.JointModelRY(), pin.SE3.Identity(), "joint1")
    model.appendBodyToJoint(
        j1,
        pin.Inertia(10.0, np.array([0, 0, -0.37]), np.diag([1.1, 1.1, 0.01])),
        pin.SE3.Identity(),
    )
    j2 = model.addJoint(
        j1,
        pin.JointModelRevoluteUnaligned(np.array(axis2, dtype=float)),
        pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.6])),
        "joint2",
    )
    body = pin.Inertia(m2, np.array(com2), np.diag([0.09, 0.09, 0.01]))
    if inertia2 is not None:
        body.inertia = inertia2  # the constructor itself refuses some impossible ones
    model.appendBodyToJoint(j2, body, pin.SE3.Identity())
    model.upperEffortLimit[:] = [120.0, 20.0]
    model.lowerEffortLimit[:] = [-120.0, -20.0]
    model.lowerPositionLimit[:] = -3.0
    model.upperPositionLimit[:] = 3.0
    model.velocityLimit[:] = 10.0
    return model


def _wrap(model: pin.Model, **kwargs) -> bt.Robot:
    return robot_from_model(
        model, name="hand_built", source="hand_built", validate=validate_model, **kwargs
    )


def test_hand_built_model_passes():
    robot = _wrap(_two_link())
    assert robot.joint_names == ["joint1", "joint2"]


@pytest.mark.parametrize(
    "kwargs, expected",
    [
        (dict(axis2=(0.0, 0.0, 0.0)), "joint 'joint2': its axis has norm 0"),
        (dict(axis2=(0.0, 2.0, 0.0)), "joint 'joint2': its axis has norm 2"),
        (dict(m2=-1.0), "joint 'joint2': mass -1 kg is negative"),
        (dict(inertia2=np.diag([0.01, 0.01, 0.5])), "joint 'joint2': the principal moments"),
        (dict(inertia2=np.diag([-0.01, 0.09, 0.09])), "not positive semi-definite"),
        (dict(m2=0.0, inertia2=np.zeros((3, 3))), "joint 'joint2' moves no mass or inertia"),
        # a point mass on the joint axis: mass, but no inertia about the axis
        (dict(m2=1.0, inertia2=np.zeros((3, 3)), com2=(0, 0, 0)), "joint 'joint2' moves no mass"),
        (dict(m2=1e308), "joint 'joint2': mass 1e+308 kg is beyond 1e+06 kg"),
        (dict(com2=(0.0, 0.0, 1e100)), "joint 'joint2': its centre of mass is 1e+100 m from"),
    ],
    ids=[
        "zero_axis",
        "non_unit_axis",
        "negative_mass",
        "triangle",
        "not_psd",
        "massless_leaf",
        "point_mass_on_axis",
        "overflowing_mass",
        "far_centre_of_mass",
    ],
)
def test_hand_built_impossible_models(kwargs, expected):
    with pytest.raises(bt.ModelError, match="hand_built") as info:
        _wrap(_two_link(**kwargs))
    assert expected in str(info.value)


def test_hand_built_joint_beyond_any_arm():
    """A joint placed 1e100 m from its parent: finite dynamics, but no arm's length."""
    model = _two_link()
    model.jointPlacements[2] = pin.SE3(np.eye(3), np.array([0.0, 0.0, -1e100]))
    with pytest.raises(bt.ModelError, match="joint 'joint2' is 1e.100 m from joint 'joint1', "
                                            "beyond 10000 m"):
        _wrap(model)


def test_two_joints_moving_the_same_inertia():
    """joint2 turns about the same axis as joint1, through the same point, with no mass between:
    M is singular though each diagonal entry is positive; both joints are named."""
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "joint1")
    j2 = model.addJoint(j1, pin.JointModelRY(), pin.SE3.Identity(), "joint2")
    model.appendBodyToJoint(
        j2, pin.Inertia(1.0, np.array([0, 0, -0.3]), np.diag([0.1, 0.1, 0.01])), pin.SE3.Identity()
    )
    model.upperEffortLimit[:] = 10.0
    model.lowerPositionLimit[:] = -3.0
    model.upperPositionLimit[:] = 3.0
    model.velocityLimit[:] = 10.0
    with pytest.raises(bt.ModelError, match="joints 'joint1', 'joint2' move the same inertia"):
        _wrap(model)


def test_built_model_limits_are_checked():
    model = _two_link()
    model.lowerPositionLimit[1], model.upperPositionLimit[1] = 1.0, -1.0
    with pytest.raises(bt.ModelError, match="joint 'joint2': lower limit 1 > upper limit -1"):
        _wrap(model)


def test_robot_edited_after_loading_is_rechecked(arm2):
    """validate_model on a Robot whose limits were changed by hand names the joint."""
    robot = bt.load_robot("direct_drive_2dof")
    robot.effort_limit = np.array([120.0, np.nan])
    robot.friction = np.array([-1.0, 0.2])
    with pytest.raises(bt.ModelError) as info:
        validate_model(robot)
    lines = str(info.value).splitlines()
    assert any("joint 'joint2'" in x and "effort limit nan" in x for x in lines)
    assert any("joint 'joint1'" in x and "viscous friction -1" in x for x in lines)


# ----------------------------------------------------------------------------------------------
# CSV trajectories (boundtrack.control.trajectories.spline_from_csv)

_CSV_OK = "t,joint1,joint2\n0,0,0\n1,0.5,0.2\n2,0,0\n"

#: id -> (file content, substrings the ConfigError must contain)
BAD_CSVS: dict[str, tuple[str | bytes, tuple[str, ...]]] = {
    "empty": ("", ("no header and data rows",)),
    "no_time_column": ("joint1,joint2\n0,0\n1,1\n", ("line 1", "first column must be the time")),
    "time_in_ms": ("t [ms],joint1,joint2\n0,0,0\n1000,1,1\n", ("line 1", "'t [ms]'", "[s]")),
    "semicolons": ("t;joint1;joint2\n0;0;0\n1;1;1\n", ("line 1", "first column")),
    "ragged_row": ("t,joint1,joint2\n0,0,0\n1,0.5\n", ("line 3", "2 values", "3 columns")),
    "text_value": ("t,joint1,joint2\n0,0,0\n1,abc,0\n", ("line 3", "'joint1'", "not a number")),
    "decimal_comma": ('t,joint1,joint2\n0,"0,5",0\n1,1,1\n', ("line 2", "'0,5' is not a number")),
    "nan_value": ("t,joint1,joint2\n0,0,0\n1,nan,0\n", ("line 3", "'joint1'", "not finite")),
    "inf_time": ("t,joint1,joint2\n0,0,0\ninf,1,0\n", ("line 3", "'t'", "not finite")),
    "time_not_increasing": (
        "t,joint1,joint2\n0,0,0\n1,1,1\n1,2,2\n",
        ("line 4", "does not come after", "increase"),
    ),
    "one_waypoint": ("t,joint1,joint2\n0,0,0\n", ("at least two waypoints", "got 1")),
    "unknown_column": ("t,joint1,elbow\n0,0,0\n1,1,1\n", ("elbow", "not joints of the robot")),
    "misspelt_column": ("t,joint1,jiont2\n0,0,0\n1,1,1\n",
                        ("jiont2", "did you mean 'joint2' for 'jiont2'?")),
    "missing_joint": ("t,joint1\n0,0\n1,1\n", ("no column for joint(s) joint2",)),
    "duplicate_column": ("t,joint1,joint1\n0,0,0\n1,1,1\n", ("joint1 appear in more than one",)),
    "no_joint_columns": ("t\n0\n1\n", ("no joint columns",)),
    "unknown_unit": (
        "t,joint1 [degrees],joint2\n0,0,0\n1,1,1\n",
        ("'joint1 [degrees]'", "unit [degrees] is unknown", "[rad] or [deg]"),
    ),
    "not_text": (b"\xff\xfe\x00\x81\x00binary", ("not UTF-8 text", "byte 0")),
}


@pytest.mark.parametrize("case", sorted(BAD_CSVS))
def test_bad_csv_trajectory(tmp_path, case):
    from boundtrack.control.trajectories import spline_from_csv

    text, expected = BAD_CSVS[case]
    path = tmp_path / "waypoints.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(bt.ConfigError) as info:
        spline_from_csv(path, ["joint1", "joint2"])
    msg = str(info.value)
    assert msg.startswith(str(path))
    for part in expected:
        assert part in msg, f"{part!r} not in {msg!r}"


def test_csv_units_and_missing_file(tmp_path):
    from boundtrack.control.trajectories import spline_from_csv

    path = tmp_path / "deg.csv"
    path.write_text("# comment line\nt,joint2 [deg],joint1\n0,0,0\n1,90,0.5\n2,0,0\n")
    traj = spline_from_csv(path, ["joint1", "joint2"])
    np.testing.assert_allclose(traj.evaluate(1.0)[0], [0.5, np.pi / 2])
    with pytest.raises(bt.ConfigError, match="no such CSV file"):
        spline_from_csv(tmp_path / "nope.csv")
    with pytest.raises(bt.ConfigError, match="unit 'grad' is unknown; use 'rad' or 'deg'"):
        spline_from_csv(path, unit="grad")


def test_trajectory_outside_the_limits_names_joint_and_time(arm2):
    from boundtrack.control.trajectories import check_limits

    far = bt.RampedSinusoid(offset=[0.0, 7.0], ramp=0.0, amplitude=0.0, omega=1.0, rate=1.0)
    with pytest.raises(
        bt.TrajectoryError, match=r"joint 'joint2' leaves its position limits .* t = 0 s"
    ):
        check_limits(arm2, far, 1.0)
    fast = bt.RampedSinusoid(offset=0.0, ramp=0.0, amplitude=[0.0, 1.0], omega=20.0, rate=100.0)
    with pytest.raises(bt.TrajectoryError, match=r"joint 'joint2' exceeds its velocity limit 10"):
        check_limits(arm2, fast, 1.0)


@pytest.mark.parametrize(
    "params, expected",
    [
        (dict(offset=[0.0, np.nan], ramp=0.0, amplitude=0.1, omega=1.0, rate=1.0), "non-finite"),
        (
            dict(offset=[0.0, 0.0, 0.0], ramp=[0.0, 0.0], amplitude=0.1, omega=1.0, rate=1.0),
            "values",
        ),
        (dict(offset=0.0, ramp=0.0, amplitude=0.1, omega=1.0, rate=-1.0), "rate a [1/s^3] must"),
        (dict(offset="abc", ramp=0.0, amplitude=0.1, omega=1.0, rate=1.0), "not a number"),
    ],
    ids=["nan", "wrong_length", "negative_rate", "text"],
)
def test_bad_trajectory_parameters(params, expected):
    with pytest.raises(bt.TrajectoryError, match=re.escape(expected)):
        bt.RampedSinusoid(**params)


def test_unknown_trajectory_type_and_parameter():
    from boundtrack.control.trajectories import make_trajectory

    with pytest.raises(bt.UnknownNameError, match="unknown trajectory type 'spiral'; known: "):
        make_trajectory("spiral")
    with pytest.raises(bt.TrajectoryError,
                       match="unknown parameter 'omgea'; did you mean 'omega'. valid parameters: "):
        make_trajectory("sinusoid", center=0.0, amplitude=0.1, omgea=1.0, omega=1.0)


# ----------------------------------------------------------------------------------------------
# Gains (boundtrack.Gains.for_robot, make_controller)


@pytest.mark.parametrize(
    "kwargs, expected",
    [
        (dict(kp=[4.5, np.nan], kd=1.0), "gain kp (joint 'joint2'): proportional gain K_p is nan"),
        (dict(kp=[4.5, -1.0], kd=1.0), "gain kp (joint 'joint2'): proportional gain K_p is -1 N.m"),
        (dict(kp=1.0, kd=0.0), "gain kd (joint 'joint1'): derivative gain K_d is 0 N.m"),
        (dict(kp=1.0, kd=1.0, ke=[0.5, 1.0]), "gain ke (joint 'joint1'): error gain K_e is 0.5"),
        (dict(kp=1.0, kd=1.0, u=[500.0, np.inf]), "gain u (joint 'joint2')"),
        (dict(kp=[1.0, 2.0, 3.0], kd=1.0), "gain kp: has 3 values but the robot has 2 joints"),
        (dict(kp={"joint1": 1.0, "joint9": 2.0}, kd=1.0), "unknown joint(s) joint9; joints: "),
        (dict(kp={"joint1": 1.0}, kd=1.0), "gain kp: no value for joint(s) joint2"),
        (dict(kp="strong", kd=1.0), "gain kp: 'strong' is not a number"),
    ],
    ids=[
        "nan",
        "negative",
        "zero",
        "sigma_below_1",
        "inf_filter",
        "wrong_length",
        "unknown_joint",
        "missing_joint",
        "text",
    ],
)
def test_bad_gains(arm2, kwargs, expected):
    with pytest.raises(bt.GainError) as info:
        bt.Gains.for_robot(arm2, **kwargs)
    assert expected in str(info.value)
    assert info.value.exit_status == 2


def test_fixed_error_gain_controllers_refuse_other_gains(arm2):
    gains = bt.Gains.for_robot(arm2, kp=1.0, kd=1.0, ke=[3.0, 2.0])
    with pytest.raises(bt.GainError, match=r"gain ke \(joint 'joint1'\): msc .* fixes"):
        bt.make_controller("msc", arm2, gains)
    with pytest.raises(bt.UnknownNameError, match="unknown controller 'pid'; known: "
                       "computed_torque, liu_zhu"):
        bt.make_controller("pid", arm2, gains)


# ----------------------------------------------------------------------------------------------
# Experiment files (boundtrack.experiment.config)

_PAPER_TOML = Path(__file__).resolve().parents[1] / "examples" / "paper_2dof.toml"


def _edit(**changes):
    """A mutation of the parsed paper_2dof.toml: {"gains.kp": value} sets, value None deletes."""

    def mutate(data):
        for key, value in changes.items():
            *tables, last = key.split(".")
            node = data
            for t in tables:
                node = node.setdefault(t, {})
            if value is None:
                node.pop(last)
            else:
                node[last] = value

    return mutate


NAN = float("nan")
#: id -> (mutation of examples/paper_2dof.toml, error class, substrings of its message)
BAD_EXPERIMENTS = {
    "unknown_top_key": (
        _edit(durration=5),
        bt.ConfigError,
        ("unknown key 'durration'", "did you mean 'duration'?", "valid keys: duration"),
    ),
    "unknown_gain_key": (
        _edit(**{"gains.Kp": 1}),
        bt.ConfigError,
        ("'Kp' in [gains]; did you mean 'kp'?", "valid keys: kp, kd"),
    ),
    "unknown_trajectory_key": (
        _edit(**{"trajectory.omega": 1}),
        bt.ConfigError,
        ("'omega' in [trajectory]", "valid keys: type"),
    ),
    "section_not_a_table": (_edit(gains=5), bt.ConfigError, ("gains must be a table",)),
    "robot_name_and_path": (
        _edit(**{"robot.path": "x.urdf"}),
        bt.ConfigError,
        ("exactly one of name",),
    ),
    "unknown_robot": (
        _edit(**{"robot.name": "r2d2"}),
        bt.UnknownNameError,
        ("unknown robot 'r2d2'", "known: ", "direct_drive_2dof, ", "panda, "),
    ),
    "missing_urdf": (
        _edit(**{"robot.name": None, "robot.path": "missing.urdf"}),
        bt.ModelError,
        ("missing.urdf: no such file",),
    ),
    "lock_unknown_joint": (
        _edit(**{"robot.locked_joints": {"elbow": 0.0}}),
        bt.ModelError,
        ("cannot lock joint 'elbow'", "joints: joint1, joint2"),
    ),
    "effort_not_a_number": (
        _edit(**{"robot.effort_limit": "big"}),
        bt.ModelError,
        ("effort limit tau_M: 'big' is not a number", "[N.m]"),
    ),
    "effort_negative": (
        _edit(**{"robot.effort_limit": [-1.0, 20.0]}),
        bt.ModelError,
        ("joint 'joint1' is -1 N.m", "> 0"),
    ),
    "friction_wrong_length": (
        _edit(**{"robot.friction": [1.0, 2.0, 3.0]}),
        bt.ModelError,
        ("viscous friction F_v: has 3 values but the robot has 2 joints (joint1, joint2)",),
    ),
    "unknown_trajectory_type": (
        _edit(**{"trajectory.type": "spiral"}),
        bt.ConfigError,
        ("type 'spiral' is unknown", "valid: paper"),
    ),
    "trajectory_wrong_joints": (
        _edit(trajectory={"type": "sinusoid", "center": [0, 0, 0], "amplitude": 0.1, "omega": 1.0}),
        bt.ConfigError,
        ("the trajectory has 3 joints", "has 2 (joint1, joint2)"),
    ),
    "trajectory_outside_limits": (
        _edit(
            trajectory={
                "type": "sinusoid",
                "center": [0, 6.2],
                "amplitude": [0.1, 0.5],
                "omega": [1, 1],
            }
        ),
        bt.TrajectoryError,
        ("joint 'joint2' leaves its position limits", "t = "),
    ),
    "gain_nan": (
        _edit(**{"gains.kp": [NAN, 4.0]}),
        bt.GainError,
        ("gain kp (joint 'joint1')", "nan", "finite"),
    ),
    "gain_with_unit_text": (
        _edit(**{"gains.kp": "4.5 N.m"}),
        bt.GainError,
        ("'4.5 N.m' is not a number",),
    ),
    "gain_wrong_length": (
        _edit(**{"gains.kp": [1, 2, 3]}),
        bt.GainError,
        ("has 3 values but the robot has 2 joints",),
    ),
    "gains_missing_kd": (_edit(**{"gains.kd": None}), bt.ConfigError, ("needs kp and kd",)),
    "unknown_controller": (
        _edit(controller="pid"),
        bt.ConfigError,
        ("controller 'pid' is unknown", "valid: liu_zhu"),
    ),
    "duration_with_unit_text": (
        _edit(duration="10 s"),
        bt.ConfigError,
        ("duration [s] must be a number, got '10 s'",),
    ),
    "duration_negative": (_edit(duration=-1), bt.ConfigError, ("duration [s]", "positive")),
    "duration_nan": (_edit(duration=NAN), bt.ConfigError, ("duration [s]", "finite")),
    "unknown_mode": (_edit(mode="discrete"), bt.ConfigError,
                     ("unknown simulation mode 'discrete'",)),
    "clip_not_boolean": (_edit(clip="yes"), bt.ConfigError, ("clip must be true or false",)),
    "q0_wrong_length": (
        _edit(**{"initial.q0": [0, 0, 0]}),
        bt.ConfigError,
        ("[initial] q0: has 3 values but the robot has 2 joints (joint1, joint2)",),
    ),
    "q0_in_degrees": (
        _edit(**{"initial.q0": [90, 45]}),
        bt.ConfigError,
        ("q0 of joint 'joint1' is 90 rad", "radians, not degrees"),
    ),
    "v0_nan": (
        _edit(**{"initial.v0": [NAN, 0]}),
        bt.ConfigError,
        ("[initial] v0 of joint 'joint1' is nan rad/s", "finite"),
    ),
    "unknown_filter_start": (
        _edit(**{"initial.filter": "warm"}),
        bt.ConfigError,
        ("filter 'warm' is unknown", "zero, steady"),
    ),
    "sampled_rate_negative": (
        _edit(**{"sampled.rate": -1000}),
        bt.ConfigError,
        ("[sampled] rate [Hz]", "positive"),
    ),
    "substeps_zero": (
        _edit(**{"sampled.substeps": 0}),
        bt.ConfigError,
        ("substeps must be a whole number >= 1",),
    ),
    "margin_not_a_fraction": (
        _edit(**{"certify.margin": 1.0}),
        bt.ConfigError,
        ("margin must be a fraction in [0, 1)",),
    ),
    "spline_unknown_unit": (
        _edit(
            trajectory={
                "type": "spline",
                "times": [0, 1],
                "points": [[0, 0], [1, 1]],
                "unit": "grad",
            }
        ),
        bt.ConfigError,
        ("unit 'grad' is unknown", "rad, deg"),
    ),
    "spline_csv_missing": (
        _edit(trajectory={"type": "spline", "csv": "nope.csv"}),
        bt.ConfigError,
        ("nope.csv: no such CSV file",),
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_EXPERIMENTS))
def test_bad_experiment(tmp_path, case):
    import tomllib

    from boundtrack.experiment.config import experiment_from_dict

    mutate, error, expected = BAD_EXPERIMENTS[case]
    data = tomllib.loads(_PAPER_TOML.read_text())
    mutate(data)
    with pytest.raises(error) as info:
        experiment_from_dict(data, where="exp.toml", base=tmp_path)
    msg = str(info.value)
    for part in expected:
        assert part in msg, f"{part!r} not in {msg!r}"
    assert info.value.exit_status == 2


def test_inline_spline_in_degrees():
    import tomllib

    from boundtrack.experiment.config import experiment_from_dict

    data = tomllib.loads(_PAPER_TOML.read_text())
    data["trajectory"] = {
        "type": "spline",
        "times": [0, 5, 10],
        "points": [[0, 0], [90, 45], [0, 0]],
        "unit": "deg",
    }
    ex = experiment_from_dict(data, where="exp.toml")
    np.testing.assert_allclose(ex.trajectory.evaluate(5.0)[0], [np.pi / 2, np.pi / 4])


@pytest.mark.parametrize(
    "content, expected",
    [
        ("duration = 10\n[robot\nname = 'x'\n", "not valid TOML: .* line 2"),
        ("duration = 10 s\n", "not valid TOML: .* line 1"),
        (b"\xff\xfe\x00", "not a UTF-8 text file"),
    ],
    ids=["unclosed_table", "unit_after_number", "not_text"],
)
def test_broken_experiment_files(tmp_path, content, expected):
    from boundtrack.experiment.config import load_experiment

    path = tmp_path / "exp.toml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(bt.ConfigError, match=expected):
        load_experiment(path)
    with pytest.raises(bt.ConfigError, match="no such experiment file"):
        load_experiment(tmp_path / "missing.toml")


# ----------------------------------------------------------------------------------------------
# docs/bad_inputs.md names only tests that exist


def test_the_bad_input_table_names_real_tests():
    """Every ``test_file.py::test_name[case, ...]`` in docs/bad_inputs.md is a test function of
    that file and each case id occurs in it; every case of the tables above has its row."""
    import ast

    tests = Path(__file__).resolve().parent
    doc = (tests.parent / "docs" / "bad_inputs.md").read_text()
    refs = re.findall(r"(test_\w+\.py)::(test_\w+)(?:\[([^\]]*)\])?", doc)
    assert len(refs) > 100
    # each test file read and parsed once: (source, its function names)
    files = {f.name: (src := f.read_text(),
                      {n.name for n in ast.walk(ast.parse(src)) if isinstance(n, ast.FunctionDef)})
             for f in tests.glob("test_*.py")}
    for file, name, cases in refs:
        assert file in files, f"{file} named in docs/bad_inputs.md does not exist"
        source, names = files[file]
        assert name in names, f"{file}::{name} named in docs/bad_inputs.md does not exist"
        for case in filter(None, (c.strip() for c in cases.split(","))):
            assert f'"{case}"' in source, f"{file}::{name}[{case}]: no such case"
    defined = set().union(*(names for _, names in files.values()))
    for name in re.findall(r"`(test_\w+)(?![\w.])", doc):  # bare names too
        assert name in defined, f"{name} named in docs/bad_inputs.md does not exist"
    for table, test in (
        (BAD_URDFS, "test_bad_urdf_is_rejected"),
        (BAD_CSVS, "test_bad_csv_trajectory"),
        (BAD_EXPERIMENTS, "test_bad_experiment"),
    ):
        for case in table:
            assert f"{test}[{case}]" in doc, f"{test}[{case}] has no row in docs/bad_inputs.md"
