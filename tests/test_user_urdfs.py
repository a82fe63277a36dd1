"""Small URDFs of the kinds users bring (one joint, joints held by a mimic group, ...): each
loads, tracks and certifies, or is refused with a message naming the joint or link at fault.

Soundness here is checked against Pinocchio's RNEA called directly on a model built from the
file, never against boundtrack's own bound code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.analysis.certificate import bound_feedforward
from boundtrack.cli.main import main
from boundtrack.model.dynamics import feedforward, feedforward_many

BOX = '<inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>'


def link(name: str, mass: float = 1.0, com: str = "0 0 0.1", i: float = 0.01) -> str:
    return (f'<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{mass}"/>'
            f"{BOX.format(i=i)}</inertial></link>")


def joint(name: str, kind: str, parent: str, child: str, *, xyz: str = "0 0 0.2",
          rpy: str = "0 0 0", axis: str = "0 1 0", extra: str = "",
          limit: str = '<limit lower="-1.5" upper="1.5" effort="50" velocity="2"/>') -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
            f"{limit}{extra}</joint>")


def write(folder: Path, name: str, *parts: str) -> Path:
    path = folder / f"{name}.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(parts)
                    + "\n</robot>\n")
    return path


def pendulum(folder: Path) -> Path:
    """One revolute joint about a horizontal axis carrying 1 kg 0.1 m off it, damped."""
    return write(folder, "pendulum", '<link name="base"/>', link("arm"),
                 joint("swing", "revolute", "base", "arm",
                       extra='<dynamics damping="0.4"/>'))


def held_gripper(folder: Path) -> Path:
    """A vertical turntable with two mimic fingers: one joint is left once the group is held."""
    return write(
        folder, "held_gripper", '<link name="base"/>', link("table"),
        link("f1", 0.1, "0 0 0.02", 1e-4), link("f2", 0.1, "0 0 0.02", 1e-4),
        joint("turn", "revolute", "base", "table", axis="0 0 1"),
        joint("finger1", "prismatic", "table", "f1", xyz="0 0.05 0.3", axis="0 1 0",
              limit='<limit lower="0" upper="0.04" effort="20" velocity="0.2"/>'),
        joint("finger2", "prismatic", "table", "f2", xyz="0 -0.05 0.3", axis="0 -1 0",
              limit='<limit lower="0" upper="0.04" effort="20" velocity="0.2"/>',
              extra='<mimic joint="finger1" multiplier="1" offset="0"/>'))


def sampled_feedforward_max(path: Path, trajectory: bt.Trajectory, duration: float,
                            samples: int = 4000) -> np.ndarray:
    """max |rnea(q, q̇d(t), q̈d(t)) + F_v q̇d(t)| over random angles in [-pi, pi] and t, by
    Pinocchio on the file itself (1-DOF revolute models only)."""
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    rng = np.random.default_rng(0)
    worst = np.zeros(model.nv)
    for t, th in zip(rng.uniform(0, duration, samples), rng.uniform(-np.pi, np.pi, samples)):
        _, v, a = trajectory.evaluate(t)
        tau = pin.rnea(model, data, np.array([th]), v, a) + model.damping * v
        worst = np.maximum(worst, np.abs(tau))
    return worst


def test_batched_feedforward_of_a_one_joint_arm_is_one_column(tmp_path: Path) -> None:
    robot = bt.load_robot(pendulum(tmp_path))
    rng = np.random.default_rng(1)
    q, v, a = (rng.uniform(-2, 2, (5, 1)) for _ in range(3))
    rows = np.array([feedforward(robot, q[k], v[k], a[k]) for k in range(5)])
    np.testing.assert_allclose(feedforward_many(robot, q, v, a), rows, rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", ["analytic", "tight"])
def test_one_joint_arm_certifies_soundly(tmp_path: Path, method: str) -> None:
    path = pendulum(tmp_path)
    robot = bt.load_robot(path)
    tr = bt.RampedSinusoid(offset=np.zeros(1), ramp=np.full(1, 0.3), amplitude=np.full(1, 0.5),
                           omega=np.full(1, 1.5), rate=np.full(1, 2.0))
    fw = bound_feedforward(robot, tr, 4.0, method=method, time_limit=2.0)
    assert np.all(sampled_feedforward_max(path, tr, 4.0) <= fw.value)


def test_cli_certifies_an_arm_left_with_one_joint_by_its_mimic_group(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = held_gripper(tmp_path)
    assert main(["certify", "--robot", str(path), "--method", "tight", "--time-limit", "2",
                 "--no-progress"]) == 0
    assert "certified" in capsys.readouterr().out


def test_proposition_1_of_a_prismatic_arm_is_in_metres(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A vertical slider: its initial error is the default prismatic offset, 0.02 m (a tenth of
    its 1 m stroke is more), and C = 0, so Eq. (26) holds from any initial state."""
    path = write(tmp_path, "slider", '<link name="base"/>', link("carriage", 2.0, "0 0 0"),
                 joint("slide", "prismatic", "base", "carriage", axis="0 0 1",
                       limit='<limit lower="-0.5" upper="0.5" effort="100" velocity="1"/>'))
    assert main(["certify", "--robot", str(path)]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "Proposition 1" in ln)
    assert "at eta = 0.02 m, m/s (the initial ||(e, ė)||" in line, line
    assert "rad" not in line and line.endswith("converges to zero from any initial state")


def test_robots_shows_a_urdf_files_joints_or_says_what_is_wrong(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots", str(held_gripper(tmp_path))]) == 0
    out = capsys.readouterr().out
    assert "(1 DOF)" in out and "turn" in out and "finger2 = 0 m (mimics finger1" in out
    bad = write(tmp_path, "no_effort", '<link name="base"/>', link("arm"),
                joint("swing", "revolute", "base", "arm",
                      limit='<limit lower="-1" upper="1" velocity="2"/>'))
    assert main(["robots", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "joint 'swing'" in err and "no effort=" in err and "Traceback" not in err


@pytest.mark.parametrize("kind,root", [("planar", False), ("floating", True),
                                       ("floating", False)])
def test_joints_of_several_coordinates_are_refused_with_a_fix_that_works(
        tmp_path: Path, kind: str, root: bool) -> None:
    """The message names the joint and says to make it fixed, which loads (``--lock``, which
    takes 1-DOF joints only, is not offered)."""
    odd = joint("odd", kind, "base" if root else "l1", "l0" if root else "l2", limit="")
    chain = (joint("j1", "revolute", "l0", "l1"), joint("j2", "revolute", "l1", "l2")) if root \
        else (joint("j1", "revolute", "base", "l1"),)
    links = ['<link name="base"/>', link("l0"), link("l1"), link("l2")] if root \
        else ['<link name="base"/>', link("l1"), link("l2")]
    path = write(tmp_path, "odd", *links, odd, *chain)
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path)
    msg = str(info.value)
    assert "joint 'odd'" in msg and 'make it fixed (type="fixed")' in msg
    assert "lock it" not in msg and "\n" not in msg
    path.write_text(path.read_text().replace(f'type="{kind}"', 'type="fixed"'))
    assert "odd" not in bt.load_urdf(path).joint_names


def test_a_joint_is_never_held_outside_its_limits(tmp_path: Path) -> None:
    """A lock asked outside a joint's range, or a mimic follower its leader would put outside
    its own, is refused naming the joint, its limits and (for a follower) the leader values
    that would do; at such a value the fix works."""
    path = held_gripper(tmp_path)
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path, locked_joints={"turn": 2.0})
    assert "joint 'turn'" in str(info.value) and "[-1.5, 1.5] rad" in str(info.value)
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(path, locked_joints={"finger1": 0.05})
    assert "joint 'finger2' mimics 'finger1'" in str(info.value)
    assert "give 'finger1' a value in [0, 0.04] m" in str(info.value)
    assert bt.load_urdf(path, locked_joints={"finger1": 0.04}).locked_joints["finger2"] == 0.04
    # a relation no leader value satisfies: follower = 2 lead + 1 with lead in [0.5, 1]
    bad = write(tmp_path, "bad_mimic", '<link name="base"/>', link("l1"), link("l2"), link("l3"),
                joint("j0", "revolute", "base", "l1"),
                joint("lead", "revolute", "l1", "l2",
                      limit='<limit lower="0.5" upper="1" effort="10" velocity="1"/>'),
                joint("follow", "revolute", "l2", "l3",
                      limit='<limit lower="-0.2" upper="0.2" effort="10" velocity="1"/>',
                      extra='<mimic joint="lead" multiplier="2" offset="1"/>'))
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(bad)
    assert "joint 'follow'" in str(info.value) and "no value of 'lead'" in str(info.value)


@pytest.mark.parametrize("urdf_name", ["../../escape", "arms/left", "", "x" * 300])
def test_a_robot_name_that_is_no_file_name_leaves_the_run_in_the_results_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        urdf_name: str) -> None:
    """track names its run after the robot, results/track/<name>.npz: a <robot name> with
    folders in it wrote the run outside results/track (or into a new folder), a long one failed
    with 'File name too long' (exit 3). Such a name gives way to the file's stem."""
    path = pendulum(tmp_path)
    path.write_text(path.read_text().replace('name="pendulum"', f'name="{urdf_name}"', 1))
    work = tmp_path / "work" / "deep"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    assert bt.load_robot(path).name == "pendulum"
    assert main(["track", "--robot", str(path), "--duration", "0.1", "--no-progress", "-q"]) == 0
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*.npz"))
    assert written == [Path("work/deep/results/track/pendulum.npz")], written
    capsys.readouterr()


@pytest.mark.parametrize("urdf_name", ["my arm", "ロボット", "arm.v2"])
def test_a_robot_name_that_is_a_file_name_is_kept(tmp_path: Path, urdf_name: str) -> None:
    path = pendulum(tmp_path)
    path.write_text(path.read_text().replace('name="pendulum"', f'name="{urdf_name}"', 1))
    assert bt.load_robot(path).name == urdf_name


STL = ("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\nvertex 0 0.1 0\n"
       "endloop\nendfacet\nendsolid t\n")


def with_mesh(folder: Path, uri: str) -> Path:
    """The pendulum, its arm drawn by the mesh ``uri``."""
    path = pendulum(folder)
    visual = f'<visual><geometry><mesh filename="{uri}"/></geometry></visual>'
    path.write_text(path.read_text().replace("</inertial></link>", f"</inertial>{visual}</link>"))
    return path


def test_a_missing_mesh_is_named_by_its_link_and_line_with_the_fix(tmp_path: Path) -> None:
    """The viewer's robot (load_visuals) with a mesh that is not there: the error was the mesh
    loader's C++ trace over seven lines ('From file: .../assimp.cpp', 'at line: 91') and, for
    any mesh, told to pass package folders. It is now one line per mesh, naming the link."""
    gone = with_mesh(tmp_path, str(tmp_path / "nowhere" / "arm.stl"))
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(gone, load_visuals=True)
    msg = str(info.value)
    assert "\n" not in msg and "From file" not in msg, msg
    line = int(msg.split("(line ")[1].split(")")[0])
    assert "link 'arm'" in msg and '<link name="arm">' in gone.read_text().splitlines()[line - 1]
    assert msg.endswith("arm.stl': no such file; fix the filename")
    assert bt.load_urdf(gone).nv == 1  # the dynamics need no mesh
    # a package nothing resolves: named, with the option that resolves it
    unresolved = with_mesh(tmp_path, "package://arm_meshes/meshes/arm.stl")
    with pytest.raises(bt.ModelError, match="package 'arm_meshes' with package_dirs=.*"
                                            "--package-dir"):
        bt.load_urdf(unresolved, load_visuals=True)
    meshes = tmp_path / "elsewhere" / "arm_meshes" / "meshes"
    meshes.mkdir(parents=True)
    (meshes / "arm.stl").write_text(STL)
    robot = bt.load_urdf(unresolved, load_visuals=True, package_dirs=[str(meshes.parent.parent)])
    assert robot.visual_model.ngeoms == 1
    # a mesh that is there but not a mesh: the loader's reason, on one line
    (tmp_path / "junk.stl").write_text("not a mesh")
    with pytest.raises(bt.ModelError) as info:
        bt.load_urdf(with_mesh(tmp_path, str(tmp_path / "junk.stl")), load_visuals=True)
    assert "junk.stl" in str(info.value) and "\n" not in str(info.value)
    assert "From file" not in str(info.value)


def test_package_paths_with_a_third_slash_resolve_like_pinocchio(tmp_path: Path) -> None:
    """package:///pkg/... (TALOS's full URDFs write it so) is found where package://pkg/... is:
    the file's own tree is searched for the package."""
    meshes = tmp_path / "arm_meshes" / "meshes"
    meshes.mkdir(parents=True)
    (meshes / "arm.stl").write_text(STL)
    urdf_dir = tmp_path / "arm_meshes" / "urdf"
    urdf_dir.mkdir()
    path = with_mesh(urdf_dir, "package:///arm_meshes/meshes/arm.stl")
    assert bt.load_urdf(path, load_visuals=True).visual_model.ngeoms == 1
