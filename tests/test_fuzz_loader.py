"""Fuzzing the loader: mutated copies of the shipped URDFs never crash boundtrack.

Hypothesis mutates models/direct_drive_2dof.urdf and example-robot-data's UR5 URDF (attribute
values set to adversarial numbers or text, attributes and elements deleted or duplicated, names
clashing, joint types changed, parent and child swapped, the file cut short or given a stray
byte). For each copy :func:`boundtrack.load_urdf` either

- raises one of boundtrack's own errors (a :class:`~boundtrack.errors.BoundtrackError`) with a
  message of non-empty lines and nothing else on the terminal, or
- returns a robot that an independent check finds physically possible: every moving body a rigid
  body, the total moving mass equal to the file's (nothing dropped silently), positive finite
  effort limits, non-empty joint ranges, M(q) positive definite, finite accelerations, and finite
  Eq. (14) torques within the strict bound even for huge errors.

Any other exception, a NaN torque or an impossible model accepted fails the test.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import boundtrack as bt
from boundtrack.model.dynamics import feedforward, forward_dynamics, mass_matrix


def _ur5_path() -> Path:
    example_robot_data = pytest.importorskip("example_robot_data")
    sub = "ur_description/urdf/ur5_robot.urdf"
    return Path(example_robot_data.getModelPath(sub)) / sub


SOURCES = {"direct_drive_2dof": lambda: bt.model_path("direct_drive_2dof"), "ur5": _ur5_path}

#: Values an attribute is set to: numbers that are wrong in one way or another, text, vectors of
#: the wrong length, and plausible numbers.
VALUES = (
    "-1", "0", "-0", "1e-320", "1e308", "1e999", "nan", "-nan", "inf", "-inf", "", " ", "abc",
    "1,5", "0x10", "1 2", "1 2 3 4", "0 0 0", "0 0 1", "1e-12 0 0", "nan 0 0", "3 3 3",
    "0.5", "2", "-2", "100", "-1e6", "revolute", "fixed", "link1", "base_link", "joint1",
)  # fmt: skip
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar", "hinge", "")


@st.composite
def mutated(draw: st.DrawFn, text: str) -> bytes:
    """The URDF ``text`` after 1-4 random mutations, serialized (possibly then cut or corrupted)."""
    root = ET.fromstring(text)
    for _ in range(draw(st.integers(1, 4))):
        elements = list(root.iter())
        elem = draw(st.sampled_from(elements))
        op = draw(
            st.sampled_from(
                ("set", "set", "set", "drop_attr", "drop", "duplicate", "rename", "type", "swap")
            )
        )
        if op == "set" and elem.attrib:
            key = draw(st.sampled_from(sorted(elem.attrib)))
            value = draw(st.one_of(st.sampled_from(VALUES), st.floats().map(repr)))
            elem.set(key, value)
        elif op == "drop_attr" and elem.attrib:
            del elem.attrib[draw(st.sampled_from(sorted(elem.attrib)))]
        elif op in ("drop", "duplicate") and elem is not root:
            parent = next(p for p in root.iter() if elem in list(p))
            if op == "drop":
                parent.remove(elem)
            else:
                parent.append(copy.deepcopy(elem))
        elif op == "rename":
            named = [e for e in elements if e.get("name") or e.get("link")]
            if named:
                target = draw(st.sampled_from(named))
                key = "name" if target.get("name") else "link"
                other = draw(st.sampled_from(named))
                target.set(key, other.get("name") or other.get("link") or "x")
        elif op == "type":
            joints = root.findall("joint")
            if joints:
                draw(st.sampled_from(joints)).set("type", draw(st.sampled_from(JOINT_TYPES)))
        elif op == "swap":
            joints = [j for j in root.findall("joint") if j.find("parent") is not None]
            joint = draw(st.sampled_from(joints)) if joints else None
            if joint is not None and joint.find("child") is not None:
                p, c = joint.find("parent"), joint.find("child")
                a, b = p.get("link"), c.get("link")  # type: ignore[union-attr]
                p.set("link", b or ""), c.set("link", a or "")  # type: ignore[union-attr]
    data = ET.tostring(root)
    corruption = draw(st.sampled_from(("none", "none", "none", "cut", "byte")))
    if corruption == "cut":
        data = data[: draw(st.integers(0, len(data)))]
    elif corruption == "byte":
        at = draw(st.integers(0, len(data)))
        data = data[:at] + bytes([draw(st.integers(0, 255))]) + data[at:]
    return data


# ----------------------------------------------------------------------------------------------
# The independent check of an accepted model


def _moving_mass_in_file(data: bytes) -> float:
    """Sum of <mass> over links that move (not welded to the root link by fixed joints) [kg]."""
    root = ET.fromstring(data)
    joints = root.findall("joint")
    children = {j.find("child").get("link") for j in joints}  # type: ignore[union-attr]
    roots = [lk.get("name") for lk in root.findall("link") if lk.get("name") not in children]
    welded = set(roots)
    grew = True
    while grew:
        grew = False
        for j in joints:
            parent = j.find("parent").get("link")  # type: ignore[union-attr]
            child = j.find("child").get("link")  # type: ignore[union-attr]
            if j.get("type") == "fixed" and parent in welded and child not in welded:
                welded.add(child)
                grew = True
    total = 0.0
    for link in root.findall("link"):
        mass = link.find("inertial/mass")
        if link.get("name") not in welded and mass is not None:
            total += float(mass.get("value"))  # type: ignore[arg-type]
    return total


def _assert_physical(robot: bt.Robot, data: bytes) -> None:
    model = robot.model
    for jid in range(1, model.njoints):
        body = model.inertias[jid]
        m, inertia = float(body.mass), np.asarray(body.inertia)
        assert np.isfinite(m) and m >= 0, (model.names[jid], m)
        assert np.all(np.isfinite(inertia)) and np.all(np.isfinite(body.lever))
        if m == 0:
            assert np.all(inertia == 0), model.names[jid]
        else:
            a, b, c = np.linalg.eigvalsh(inertia)
            slack = 1e-4 * abs(c) + 1e-12 * m
            assert a >= -slack and a + b >= c - slack, (model.names[jid], a, b, c)
    # nothing dropped: the moving mass of the model is the moving mass written in the file
    file_mass = _moving_mass_in_file(data)
    model_mass = float(sum(model.inertias[j].mass for j in range(1, model.njoints)))
    assert model_mass == pytest.approx(file_mass, rel=1e-9, abs=1e-12)
    assert np.all(np.isfinite(robot.effort_limit)) and np.all(robot.effort_limit > 0)
    assert np.all(robot.friction >= 0) and np.all(np.isfinite(robot.friction))
    assert np.all(robot.lower < robot.upper)
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    n = robot.nv
    gains = bt.Gains.for_robot(robot, kp=1.0, kd=1.0, ke=2.0, kxi=2.0)
    ctrl = bt.make_controller("liu_zhu", robot, gains)
    for _ in range(5):
        q = robot.configuration(rng.uniform(lo, hi))
        assert np.linalg.eigvalsh(mass_matrix(robot, q))[0] > 0
        v = rng.uniform(-1, 1, n)
        assert np.all(np.isfinite(forward_dynamics(robot, q, v, rng.uniform(-1, 1, n))))
        e, xi = rng.choice([-1e300, 1e300, 0.0, 1e-3], (2, n))
        qd, qdd = rng.uniform(-1, 1, n), rng.uniform(-10, 10, n)
        with np.errstate(over="ignore"):
            tau = ctrl.torque(q, e, xi, qd, qdd)
        assert np.all(np.isfinite(tau))
        bound = np.abs(feedforward(robot, q, qd, qdd)) + ctrl.feedback_bound
        assert np.all(np.abs(tau) <= bound * (1 + 1e-15))


# ----------------------------------------------------------------------------------------------


def _fuzz(source: str, examples: int, tmp_path_factory, capfd, outcomes: dict) -> None:
    text = SOURCES[source]().read_text()
    folder = tmp_path_factory.mktemp(f"fuzz_{source}")
    path = folder / "mutant.urdf"

    @settings(
        max_examples=examples,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )
    @given(data=mutated(text))
    def check(data: bytes) -> None:
        path.write_bytes(data)
        try:
            robot = bt.load_urdf(path)
        except bt.BoundtrackError as exc:
            lines = str(exc).splitlines()
            assert lines and all(line.strip() for line in lines), repr(str(exc))
            outcomes["rejected"] += 1
        else:
            _assert_physical(robot, data)
            outcomes["accepted"] += 1
        assert capfd.readouterr().err == ""

    check()


@pytest.mark.parametrize("source", sorted(SOURCES))
def test_fuzzed_urdfs_fail_cleanly(source, tmp_path_factory, capfd):
    outcomes = {"rejected": 0, "accepted": 0}
    _fuzz(source, 150, tmp_path_factory, capfd, outcomes)
    # both outcomes occur: the mutations are not all fatal, nor all harmless
    assert outcomes["rejected"] > 0 and outcomes["accepted"] > 0, outcomes


@pytest.mark.slow
@pytest.mark.parametrize("source", sorted(SOURCES))
def test_fuzzed_urdfs_fail_cleanly_slow(source, tmp_path_factory, capfd):
    outcomes = {"rejected": 0, "accepted": 0}
    _fuzz(source, 2000, tmp_path_factory, capfd, outcomes)
    assert outcomes["rejected"] > 0 and outcomes["accepted"] > 0, outcomes


def test_the_physical_check_rejects_a_dropped_inertial(tmp_path):
    """The check above is not vacuous: a model that lost a link's mass (as Pinocchio does with a
    malformed <inertial>) fails it."""
    data = bt.model_path("direct_drive_2dof").read_bytes()
    robot = bt.load_robot("direct_drive_2dof")
    robot.model.inertias[2] = pin.Inertia(0.0, np.zeros(3), np.zeros((3, 3)))  # link2's 2 kg gone
    with pytest.raises(AssertionError):
        _assert_physical(robot, data)
