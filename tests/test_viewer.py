"""The meshcat replay: scene contents (known answers from the planar arm's closed form), the HTML
export, robot lookup, and the live server's safety (127.0.0.1 only, clean shutdown)."""

from __future__ import annotations

import asyncio
import fcntl
import html
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import time
import urllib.error
import urllib.request
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import umsgpack

import boundtrack as bt
from boundtrack import viewer
from boundtrack.errors import MissingDependencyError
from boundtrack.sim.run import RUN_ARRAYS

meshcat, mg = viewer.meshcat, viewer.mg  # imported by boundtrack.viewer, quietly
L1, L2 = 0.6006122448979592, 0.4  # [m] link lengths of models/direct_drive_2dof.urdf


# ------------------------------------------------------------------------------------------
# fixtures and helpers


@pytest.fixture(scope="module")
def run2(arm2: bt.Robot, paper_gains: bt.Gains) -> bt.Run:
    """3 s of the paper's liu_zhu run on the 2-DOF arm, sampled at 200 Hz."""
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    return bt.simulate(ctrl, bt.paper_trajectory(), 3.0, rate=200)


@pytest.fixture(scope="module")
def scene2(run2: bt.Run) -> viewer.Scene:
    return viewer.build_scene(run2)


@pytest.fixture(scope="module")
def run_file(run2: bt.Run, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run2.save(tmp_path_factory.mktemp("runs") / "arm2.npz")


def _planar(q: np.ndarray, along: float) -> np.ndarray:
    """World point at ``along`` [m] down link 2 (closed form: joints about +y, q = 0 hangs down)."""
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    x = -L1 * np.sin(q1) - along * np.sin(q12)
    z = -L1 * np.cos(q1) - along * np.cos(q12)
    return np.stack([x, np.zeros_like(x), z], axis=-1)


def _decoded(scene: viewer.Scene) -> list[dict]:
    return [umsgpack.unpackb(m) for m in scene.messages()]


def _clips(scene: viewer.Scene) -> dict[str, dict]:
    anim = _decoded(scene)[-1]
    assert anim["type"] == "set_animation"
    return {a["path"]: a["clip"] for a in anim["animations"]}


def _track(clip: dict, name: str) -> tuple[np.ndarray, np.ndarray]:
    (track,) = [t for t in clip["tracks"] if t["name"] == "." + name]
    keys = track["keys"]
    return np.array([k["time"] for k in keys], float), np.array([k["value"] for k in keys], float)


def _listening(port: int) -> list[str]:
    """Local addresses of LISTEN sockets on ``port`` (from /proc/net/tcp and tcp6)."""
    out = []
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        if not os.path.exists(table):
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, _, state = line.split()[1:4]
            addr, p = local.split(":")
            if state != "0A" or int(p, 16) != port:
                continue
            raw = bytes.fromhex(addr)
            if v6:
                raw = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                out.append(socket.inet_ntop(socket.AF_INET6, raw))
            else:
                out.append(socket.inet_ntop(socket.AF_INET, raw[::-1]))
    return out


def _host_addresses() -> list[tuple[int, tuple]]:
    """(family, sockaddr) of every non-loopback address of this machine's interfaces."""
    found: list[tuple[int, tuple]] = []
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for _, name in socket.if_nameindex():
            try:
                req = struct.pack("256s", name.encode()[:15])
                addr = socket.inet_ntoa(fcntl.ioctl(probe.fileno(), 0x8915, req)[20:24])
            except OSError:  # SIOCGIFADDR: no IPv4 address on this interface
                continue
            if not addr.startswith("127."):
                found.append((socket.AF_INET, (addr,)))
    finally:
        probe.close()
    if os.path.exists("/proc/net/if_inet6"):
        for line in Path("/proc/net/if_inet6").read_text().splitlines():
            hexaddr, index, _, scope = line.split()[:4]
            addr = socket.inet_ntop(socket.AF_INET6, bytes.fromhex(hexaddr))
            if addr == "::1":
                continue
            scope_id = int(index, 16) if int(scope, 16) == 0x20 else 0  # link-local needs it
            found.append((socket.AF_INET6, (addr, 0, scope_id)))
    return found


def _refused(family: int, sockaddr: tuple, port: int) -> bool:
    s = socket.socket(family, socket.SOCK_STREAM)
    s.settimeout(3.0)
    try:
        s.connect((sockaddr[0], port, *sockaddr[1:]))
    except ConnectionRefusedError:
        return True
    except OSError as exc:  # unreachable counts as not served, but say so
        print(f"connecting to {sockaddr[0]}:{port}: {exc}")
        return True
    else:
        return False
    finally:
        s.close()


def _assert_loopback_only(port: int) -> None:
    listening = _listening(port)
    assert listening == ["127.0.0.1"], f"port {port} listens on {listening}"
    addresses = _host_addresses()
    if not addresses:
        reason = "this machine has no non-loopback address to try connections on"
        print(f"\nskipped: {reason}")
        pytest.skip(reason)
    for family, sockaddr in addresses:
        assert _refused(family, sockaddr, port), f"{sockaddr[0]}:{port} accepted a connection"
    with socket.create_connection((viewer.HOST, port), timeout=3.0):
        pass  # and the loopback address does serve


def _get(url: str, **headers: str) -> tuple[int, bytes]:
    req = urllib.request.Request(url, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=5) as resp:
            return resp.status, resp.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


# ------------------------------------------------------------------------------------------
# the scene


def test_recorder_keeps_latest_state_parents_first_animation_last() -> None:
    rec = viewer.SceneRecorder()
    vis = meshcat.Visualizer(window=rec)
    anim = meshcat.animation.Animation()
    with anim.at_frame(vis, 0) as f:
        f["a/b"].set_transform(np.eye(4))
    vis.set_animation(anim)  # sent first, must still come last
    vis["a/b"].set_object(mg.Sphere(0.1))
    vis["a"].set_object(mg.Box([1, 1, 1]))
    vis["a/b"].set_object(mg.Sphere(0.2))  # replaces the first sphere
    vis["a/b"].set_transform(np.diag([1.0, 1, 1, 1]))
    vis["gone/x"].set_object(mg.Sphere(0.3))
    vis["gone"].delete()
    msgs = [umsgpack.unpackb(m) for m in rec.messages()]
    kinds = [(m["type"], m["path"]) for m in msgs]
    assert kinds == [
        ("set_object", "/meshcat/a"),
        ("set_object", "/meshcat/a/b"),
        ("set_transform", "/meshcat/a/b"),
        ("set_animation", ""),
    ]
    assert msgs[1]["object"]["geometries"][0]["radius"] == 0.2
    assert rec.wait() == "ok" and vis.wait() == "ok"  # never blocks for a browser
    assert 'id="boundtrack-scene"' in vis.static_html()  # meshcat's export works too
    vis.close()  # and closing is harmless (meshcat's own window raises AttributeError)


def test_animation_is_real_time_and_follows_the_closed_form(
    scene2: viewer.Scene, run2: bt.Run
) -> None:
    clips = _clips(scene2)
    clip = clips[f"/meshcat/{viewer.ROOT}/actual/link2_0"]
    assert clip["fps"] == viewer.DEFAULT_FPS
    frames, pos = _track(clip, "position")
    tau = frames / clip["fps"]  # playback time [s]
    assert tau[-1] == pytest.approx(run2.duration, abs=1e-12)  # speed 1: real time
    assert np.all(np.diff(tau) > 0) and scene2.duration == pytest.approx(run2.duration)
    q = np.column_stack([np.interp(run2.t[0] + tau, run2.t, run2.q[:, j]) for j in range(2)])
    # the animated node is placed where Pinocchio puts link 2's box: 0.2 m down the link
    np.testing.assert_allclose(pos, _planar(q, 0.2), atol=1e-9)
    _, quat = _track(clip, "quaternion")  # three.js order (x, y, z, w): a turn about +y
    half = 0.5 * (q[:, 0] + q[:, 1])
    np.testing.assert_allclose(np.abs(quat), np.abs(np.column_stack(
        [0 * half, np.sin(half), 0 * half, np.cos(half)])), atol=1e-9)


def test_ghost_is_translucent_and_at_the_desired_motion(
    scene2: viewer.Scene, run2: bt.Run
) -> None:
    frames, pos = _track(_clips(scene2)[f"/meshcat/{viewer.ROOT}/desired/link2_0"], "position")
    tau = frames / viewer.DEFAULT_FPS
    qd = np.column_stack([np.interp(tau, run2.t, run2.q_des[:, j]) for j in range(2)])
    np.testing.assert_allclose(pos, _planar(qd, 0.2), atol=1e-9)
    ghost = [
        m for m in _decoded(scene2)
        if m["type"] == "set_object" and "/desired/" in m["path"]
    ]
    assert len(ghost) == 5  # every visual of the arm
    for m in ghost:
        (mat,) = m["object"]["materials"]
        assert mat["transparent"] and mat["opacity"] == viewer.GHOST_OPACITY
        assert mat["color"] == viewer.GHOST_COLOR and mat["depthWrite"] is False


def test_paths_are_the_tool_paths(scene2: viewer.Scene, run2: bt.Run) -> None:
    assert scene2.ee_frame == "tool"  # the last body on joint 2
    lines = {
        m["path"].rsplit("/", 1)[1]: m["object"]
        for m in _decoded(scene2)
        if m["type"] == "set_object" and "/ee_paths/" in m["path"]
    }
    assert set(lines) == {"actual", "desired"}
    for key, q in (("actual", run2.q), ("desired", run2.q_des)):
        attr = lines[key]["geometries"][0]["data"]["attributes"]["position"]
        pts = np.frombuffer(attr["array"].data, dtype=np.float32).reshape(-1, 3)
        assert lines[key]["object"]["type"] == "Line"
        np.testing.assert_allclose(pts[[0, -1]], _planar(q[[0, -1]], L2), atol=1e-6)
        assert len(pts) == len(run2.t)  # 601 samples < MAX_PATH_POINTS: all drawn


def test_primitives_have_the_urdf_sizes(scene2: viewer.Scene) -> None:
    objs = {
        m["path"].split("/")[-2]: m for m in _decoded(scene2)
        if m["type"] == "set_object" and "/actual/" in m["path"]
    }
    geo = {name: m["object"]["geometries"][0] for name, m in objs.items()}
    assert (geo["link1_0"]["width"], geo["link1_0"]["height"], geo["link1_0"]["depth"]) == (
        pytest.approx(0.05), pytest.approx(0.05), pytest.approx(L1))
    assert geo["base_link_0"]["type"] == "BoxGeometry"
    assert geo["link2_1"]["type"] == "CylinderGeometry"
    assert geo["link2_1"]["radiusTop"] == pytest.approx(0.035)
    assert geo["link2_1"]["height"] == pytest.approx(0.07)
    # URDF colours (urdfdom keeps them in single precision: +-1 level per channel)
    for name, rgba in (("link1_0", (0.20, 0.45, 0.80)), ("link2_0", (0.90, 0.55, 0.15))):
        color = objs[name]["object"]["materials"][0]["color"]
        got = [(color >> 16) & 255, (color >> 8) & 255, color & 255]
        np.testing.assert_allclose(got, 255 * np.array(rgba), atol=1.0)
    # three.js cylinders run along y: their shape node turns y onto z
    (shape_tf,) = [
        m for m in _decoded(scene2)
        if m["type"] == "set_transform" and m["path"].endswith("actual/link2_1/shape")
    ]
    R = np.array(shape_tf["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(R[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)


def test_camera_sees_the_planar_arm_from_the_side(scene2: viewer.Scene) -> None:
    cam = scene2.camera
    assert cam[1] < 0 and abs(cam[0]) < 1e-9  # along -y, the normal of the arm's x-z plane
    assert 0 < cam[2] < 0.5 * abs(cam[1])  # a little above
    (prop,) = [m for m in _decoded(scene2) if m["type"] == "set_property"]
    assert prop["property"] == "position"
    np.testing.assert_allclose(prop["value"], [cam[0], cam[2], -cam[1]])
    np.testing.assert_allclose(scene2.center[1], 0.0, atol=1e-12)


def test_speed_scales_the_playback(run2: bt.Run) -> None:
    fast = viewer.build_scene(run2, speed=2.0, fps=20.0, ghost=False, paths=False)
    clips = _clips(fast)
    assert not any("/desired/" in p for p in clips)
    frames, _ = _track(clips[f"/meshcat/{viewer.ROOT}/actual/link1_0"], "position")
    assert frames[-1] / 20.0 == pytest.approx(run2.duration / 2.0, abs=1e-12)
    assert fast.duration == pytest.approx(run2.duration / 2.0)
    assert fast.frames == frames.size == 31


@pytest.mark.parametrize(
    ("options", "needle"),
    [
        ({"speed": 0.0}, "speed"),
        ({"fps": -5}, "fps"),
        ({"fps": 1e4}, "lower fps"),
        ({"ee_frame": "nowhere"}, "frames: universe"),
        ({"camera": [0, 0, 0]}, "camera"),
    ],
)
def test_bad_options_are_named(run2: bt.Run, options: dict, needle: str) -> None:
    with pytest.raises(bt.InputError, match=needle):
        viewer.build_scene(run2, **options)


@pytest.mark.parametrize("at", [-0.5, 3.5])
def test_a_screenshot_time_outside_the_replay_is_refused_before_a_browser_starts(
        scene2: viewer.Scene, tmp_path: Path, at: float) -> None:
    """The replay plays scene2.duration seconds; a time past its end (or before 0) is named,
    with the range, instead of silently showing the last (or first) frame."""
    assert scene2.duration < 3.5
    with pytest.raises(bt.InputError, match=rf"at = {at:g} s .*from 0 to {scene2.duration:g} s"):
        viewer.screenshot(scene2, tmp_path / "shot.png", at=at,
                          executable=str(tmp_path / "no-browser"))
    assert not list(tmp_path.iterdir())


def test_a_run_with_non_finite_angles_is_refused(run2: bt.Run) -> None:
    bad = bt.Run(**{k: getattr(run2, k).copy() for k in RUN_ARRAYS},
                 metadata=dict(run2.metadata))
    bad.q[100:, 1] = np.nan
    with pytest.raises(bt.InputError, match=r"not finite from t = 0.5 s"):
        viewer.build_scene(bad)


# ------------------------------------------------------------------------------------------
# framing (camera and grid) and colours, checked against Pinocchio's own kinematics and meshes


@pytest.fixture(scope="module")
def ur5_run() -> bt.Run:
    """2 s of UR5 motion: every joint swings about the zero posture, q_d a little ahead [rad]."""
    t = np.linspace(0.0, 2.0, 201)
    amp = np.array([0.8, 0.6, 0.9, 0.5, 0.7, 0.6])  # [rad]
    omega = np.array([1.0, 1.5, 2.0, 2.5, 3.0, 3.5])  # [rad/s]
    q = amp * np.sin(np.outer(t, omega))
    q_des = amp * np.sin(np.outer(t + 0.1, omega))
    z = np.zeros_like(q)
    return bt.Run(t=t, q=q, v=z, q_des=q_des, qd_des=z, e=q_des - q, xi=z, tau=z,
                  metadata={"robot": "ur5"})


@pytest.fixture(scope="module")
def ur5_scene(ur5_run: bt.Run) -> viewer.Scene:
    return viewer.build_scene(ur5_run)


def _visual_extent(robot: bt.Robot, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(lowest x, y, z; highest x, y, z; lowest z of the base) [m] of every visual at each row of
    joint angles, from Pinocchio's forward kinematics and its own copy of the meshes (assimp)."""
    import pinocchio as pin

    model, vmodel = robot.model, robot.visual_model
    data, gdata = model.createData(), pin.GeometryData(vmodel)
    verts = [np.asarray(o.geometry.vertices()) for o in vmodel.geometryObjects]
    lo, hi, base = np.full(3, np.inf), np.full(3, -np.inf), np.inf
    for theta in rows:
        pin.forwardKinematics(model, data, robot.configuration(theta))
        pin.updateGeometryPlacements(model, data, vmodel, gdata)
        for k, obj in enumerate(vmodel.geometryObjects):
            M = gdata.oMg[k]
            world = verts[k] @ M.rotation.T + M.translation
            lo, hi = np.minimum(lo, world.min(axis=0)), np.maximum(hi, world.max(axis=0))
            if obj.parentJoint == 0:
                base = min(base, float(world[:, 2].min()))
    return lo, hi, base


def _message(scene: viewer.Scene, kind: str, path: str) -> dict:
    (m,) = [m for m in _decoded(scene) if m["type"] == kind and m["path"] == path]
    return m


def _matrix(message: dict) -> np.ndarray:
    return np.array(message["matrix"], dtype=float).reshape(4, 4).T  # three.js: column-major


def test_ur5_camera_looks_into_the_arms_box_and_the_grid_lies_under_its_base(
    ur5_scene: viewer.Scene, ur5_run: bt.Run
) -> None:
    robot = ur5_scene.robot
    lo, hi, base = _visual_extent(robot, np.vstack([ur5_run.q, ur5_run.q_des]))
    target = ur5_scene.target
    assert np.all(lo < target) and np.all(target < hi), (lo, target, hi)
    # the scene's box holds every visual at every sample, and little more (the meshes' outlines)
    assert np.all(ur5_scene.box[0] <= lo + 1e-9) and np.all(ur5_scene.box[1] >= hi - 1e-9)
    np.testing.assert_allclose(ur5_scene.box, [lo, hi], atol=0.05)
    # the scene is moved by -target (the camera looks at the origin); the grid by the same
    # shift, raised to the floor: in the arm's coordinates it lies at the base's lowest point
    np.testing.assert_allclose(_matrix(_message(ur5_scene, "set_transform", "/meshcat"))[:3, 3],
                               -target, atol=1e-12)
    grid = _matrix(_message(ur5_scene, "set_transform", "/Grid"))
    np.testing.assert_allclose(grid[:3, :3], np.eye(3), atol=1e-12)
    assert grid[2, 3] + target[2] == pytest.approx(base, abs=1e-6)
    assert ur5_scene.floor == pytest.approx(base, abs=1e-6)
    lines = _message(ur5_scene, "set_object", "/Grid")["object"]
    pts = np.frombuffer(lines["geometries"][0]["data"]["attributes"]["position"]["array"].data,
                        dtype=np.float32).reshape(-1, 3)
    assert lines["object"]["type"] == "LineSegments" and np.all(pts[:, 2] == 0)  # horizontal
    footprint = pts[:, :2] + grid[:2, 3] + target[:2]
    assert np.all(footprint.min(axis=0) < lo[:2]) and np.all(footprint.max(axis=0) > hi[:2])
    # the camera comes before any geometry, so a page frames the arm from its first message on
    kinds = [(m["type"], m["path"]) for m in _decoded(ur5_scene)]
    first_shape = next(i for i, (_, path) in enumerate(kinds) if "/shape" in path)
    assert kinds.index(("set_property", "/Cameras/default/rotated/<object>")) < first_shape
    assert kinds.index(("set_object", "/Grid")) < first_shape


def test_planar_arm_box_and_floor_follow_the_closed_form(
    scene2: viewer.Scene, run2: bt.Run
) -> None:
    # joint 1 at the origin, the base box 0.2 x 0.2 x 0.1 m standing on z = 0 above it; the
    # tool (0.4 m down link 2) reaches farthest
    tip = _planar(np.vstack([run2.q, run2.q_des]), L2)
    assert scene2.floor == pytest.approx(0.0, abs=1e-12)
    assert scene2.box[0, 2] <= tip[:, 2].min() and scene2.box[1, 2] >= 0.1 - 1e-12
    assert scene2.box[0, 0] <= min(tip[:, 0].min(), -0.1) + 1e-12
    assert np.all(scene2.box[0] < scene2.target) and np.all(scene2.target < scene2.box[1])


def _dae_diffuse(path: str) -> np.ndarray:
    """The diffuse colours (RGB in [0, 1]) of a COLLADA file's effects, read with ElementTree."""
    import xml.etree.ElementTree as ET

    found = []
    for el in ET.parse(path).iter():
        if el.tag.endswith("}diffuse"):
            for color in el:
                if color.tag.endswith("}color"):
                    found.append([float(v) for v in color.text.split()[:3]])
    return np.array(found)


def test_ur5_is_drawn_in_its_meshes_own_colours(ur5_scene: viewer.Scene) -> None:
    colours: dict[str, np.ndarray] = {}
    for m in _decoded(ur5_scene):
        if m["type"] == "set_object" and "/actual/" in m["path"]:
            (mat,) = m["object"]["materials"]
            attrs = m["object"]["geometries"][0]["data"]["attributes"]
            assert mat["vertexColors"] and mat["color"] == 0xFFFFFF  # meshcat sends 2: truthy
            rgb = np.frombuffer(attrs["color"]["array"].data, dtype=np.float32).reshape(-1, 3)
            colours[m["path"].split("/")[-2]] = np.unique(np.round(rgb * 255), axis=0)
    distinct = np.unique(np.vstack(list(colours.values())), axis=0)
    assert len(distinct) > 1  # not one grey
    by_name = {o.name: o for o in ur5_scene.robot.visual_model.geometryObjects}
    for name, used in colours.items():
        # each colour drawn is a diffuse colour the link's DAE file declares
        declared = np.round(_dae_diffuse(by_name[name].meshPath) * 255)
        assert all(np.abs(declared - c).max(axis=1).min() <= 1 for c in used), name
    # the upper arm: dark joint covers, the grey tube and the blue caps (three of its effects)
    assert len(colours["upper_arm_link_0"]) >= 3
    decoded = _decoded(ur5_scene)
    ghost = [m for m in decoded if m["type"] == "set_object" and "/desired/" in m["path"]]
    assert ghost and all(m["object"]["materials"][0]["color"] == viewer.GHOST_COLOR for m in ghost)


def test_urdf_colours_resolve_named_and_inline_materials(tmp_path: Path) -> None:
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<robot name="arm"><material name="teal"><color rgba="0 0.5 0.5 1"/></material>'
        '<link name="base"><visual><geometry><box size="1 1 1"/></geometry>'
        '<material name="teal"/></visual>'
        '<visual><geometry><sphere radius="1"/></geometry></visual></link>'
        '<link name="tip"><visual><geometry><box size="1 1 1"/></geometry>'
        '<material name="own"><color rgba="1 0 0 0.5"/></material></visual></link></robot>'
    )
    assert viewer.urdf_colors(urdf) == {"base_0": (0.0, 0.5, 0.5, 1.0), "tip_0": (1, 0, 0, 0.5)}
    # a DOCTYPE (entities the XML parser would expand) is not read: Pinocchio's colours then
    urdf.write_text('<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY c "1 0 0 1">]>'
                    + urdf.read_text())
    assert viewer.urdf_colors(urdf) == {}


# ------------------------------------------------------------------------------------------
# the run's robot


def _synthetic(robot: str, dof: int, **meta: object) -> bt.Run:
    t = np.linspace(0.0, 1.0, 11)
    q = np.outer(t, np.linspace(0.1, 0.3, dof))
    z = np.zeros_like(q)
    return bt.Run(t=t, q=q, v=z, q_des=q, qd_des=z, e=z, xi=z, tau=z,
                  metadata={"robot": robot, **meta})


def test_robot_is_found_without_locked_joints_or_package_dirs(run2: bt.Run) -> None:
    assert "locked_joints" not in run2.metadata and "package_dirs" not in run2.metadata
    robot = viewer.robot_for_run(run2)
    assert robot.visual_model is not None and robot.visual_model.ngeoms == 5


def test_robot_without_visuals_is_reloaded_with_them(run2: bt.Run, arm2: bt.Robot) -> None:
    assert arm2.visual_model is None
    assert viewer.robot_for_run(run2, arm2).visual_model is not None


def test_missing_robot_names_the_fix(run2: bt.Run) -> None:
    lost = _synthetic("no_such_arm", 2, robot_source="/nowhere/arm.urdf")
    with pytest.raises(bt.ModelError, match=r"/nowhere/arm.urdf does not exist.*--robot"):
        viewer.robot_for_run(lost)
    assert viewer.robot_for_run(lost, "direct_drive_2dof").nv == 2
    with pytest.raises(bt.ModelError, match="no 'robot'"):
        viewer.robot_for_run(bt.Run(**{k: getattr(lost, k) for k in RUN_ARRAYS}))


def test_joint_mismatch_is_reported() -> None:
    with pytest.raises(bt.ModelError, match=r"3 joints but robot 'direct_drive_2dof' has 2"):
        viewer.robot_for_run(_synthetic("direct_drive_2dof", 3))
    wrong = _synthetic("direct_drive_2dof", 2, joint_names=["shoulder", "elbow"])
    with pytest.raises(bt.ModelError, match="shoulder, elbow are not"):
        viewer.robot_for_run(wrong)


def test_locked_joints_of_the_run_are_used() -> None:
    run = _synthetic("panda", 7, locked_joints={"panda_finger_joint1": 0.01,
                                                "panda_finger_joint2": 0.01})
    robot = viewer.robot_for_run(run)
    assert robot.nv == 7 and robot.locked_joints["panda_finger_joint1"] == 0.01
    # the fingers stay drawn, at the locked opening
    assert any("finger" in g.name for g in robot.visual_model.geometryObjects)
    # a run that records its URDF but not the locks: the file alone has 9 joints, the name's
    # default locks (the catalog's) give the run's 7
    source = bt.load_robot("panda").source
    robot = viewer.robot_for_run(_synthetic("panda", 7, robot_source=source))
    assert robot.nv == 7 and set(robot.locked_joints) == {"panda_finger_joint1",
                                                          "panda_finger_joint2"}


def test_ur5_meshes_come_from_package_paths(tmp_path: Path) -> None:
    robot = bt.load_robot("ur5", load_visuals=True)
    for obj in robot.visual_model.geometryObjects:
        assert obj.meshPath.endswith(".dae")
        shape, placement = viewer.geometry_to_meshcat(obj)
        assert isinstance(shape, mg.TriangularMeshGeometry)
        # trimesh's reading of the file spans what Pinocchio's (assimp's) does [m]
        ours, theirs = shape.vertices.astype(float), np.asarray(obj.geometry.vertices())
        np.testing.assert_allclose(ours.min(axis=0), theirs.min(axis=0), atol=1e-6)
        np.testing.assert_allclose(ours.max(axis=0), theirs.max(axis=0), atol=1e-6)
        assert shape.faces.max() < len(shape.vertices) and shape.color.shape == ours.shape
        np.testing.assert_array_equal(placement, np.eye(4))
    (upper,) = [o for o in robot.visual_model.geometryObjects if o.name.startswith("upper_arm")]
    shape, _ = viewer.geometry_to_meshcat(upper)
    assert shape.vertices[:, 2].max() == pytest.approx(0.4845, abs=5e-4)  # the DAE's top [m]
    # a <mesh scale> reaches the drawn vertices (Pinocchio applies it when loading)
    urdf = tmp_path / "scaled.urdf"
    inertial = ('<inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" '
                'iyz="0"/></inertial>')
    urdf.write_text(
        f'<robot name="scaled"><link name="base"/><joint name="j" type="revolute">'
        f'<parent link="base"/><child link="l"/><axis xyz="0 0 1"/>'
        f'<limit effort="1" lower="-1" upper="1" velocity="1"/></joint><link name="l">{inertial}'
        f'<visual><geometry><mesh filename="{upper.meshPath}" scale="2 2 2"/></geometry></visual>'
        f"</link></robot>"
    )
    scaled = bt.load_urdf(urdf, load_visuals=True)
    big, placement = viewer.geometry_to_meshcat(scaled.visual_model.geometryObjects[0])
    np.testing.assert_allclose(np.ptp(big.vertices, axis=0), 2 * np.ptp(shape.vertices, axis=0),
                               rtol=1e-6)
    np.testing.assert_array_equal(placement, np.eye(4))


def test_capsule_mesh_has_the_capsule_extent() -> None:
    cap = viewer.geometry._capsule(0.1, 0.5)
    np.testing.assert_allclose(cap.vertices.min(axis=0), [-0.1, -0.1, -0.35], atol=1e-6)
    np.testing.assert_allclose(cap.vertices.max(axis=0), [0.1, 0.1, 0.35], atol=1e-6)
    assert cap.faces.max() < len(cap.vertices)


# ------------------------------------------------------------------------------------------
# HTML export


def test_export_is_one_self_contained_page(scene2: viewer.Scene, tmp_path: Path) -> None:
    path = viewer.export_html(scene2, tmp_path / "replay.html")
    text = path.read_text(encoding="utf-8")
    tags: list[tuple[str, dict]] = []

    class Tags(HTMLParser):
        def handle_starttag(self, tag: str, attrs: list) -> None:
            tags.append((tag, dict(attrs)))

    Tags().feed(text)
    scripts = [a for t, a in tags if t == "script"]
    assert len(scripts) == 4  # info, viewer, scene, start-up: all inline
    assert not [a for _, a in tags if "src" in a or "href" in a]  # nothing fetched
    assert "viewer.connect(" not in text.rsplit("<script>", 1)[1]  # no server needed
    assert "package://" not in text  # meshes inline
    assert len([line for line in text.split('id="boundtrack-scene">')[1].split("</script>")[0]
                .split() if line]) == len(scene2.messages())
    info = json.loads(text.split('id="boundtrack-info">')[1].split("</script>")[0])
    assert info["duration"] == pytest.approx(scene2.duration)
    assert info["robot"] == "direct_drive_2dof"
    assert not list(tmp_path.glob(".replay.html.*"))  # no temporary file left


def test_export_writes_atomically(run2: bt.Run, tmp_path: Path) -> None:
    target = tmp_path / "replay.html"
    target.write_text("previous page")
    with pytest.raises(bt.InputError):
        viewer.export_html(run2, target, fps=0)
    assert target.read_text() == "previous page"
    with pytest.raises(bt.InputError, match="ending in .html"):
        viewer.export_html(run2, tmp_path / "replay.png")
    with pytest.raises(bt.InputError, match="scene options"):
        viewer.export_html(viewer.build_scene(run2, paths=False), target, fps=10)


def test_show_run_writes_html(run2: bt.Run, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = viewer.show_run(run2, html=tmp_path / "done.html", port=1, ghost=False)
    assert path == tmp_path / "done.html" and path.stat().st_size > 500_000
    assert "wrote" in capsys.readouterr().out


# ------------------------------------------------------------------------------------------
# live server


def test_server_listens_on_loopback_only(scene2: viewer.Scene) -> None:
    with viewer.ReplayServer(scene2, port=0) as server:
        assert server.url == f"http://127.0.0.1:{server.port}/"
        _assert_loopback_only(server.port)
        status, body = _get(server.url)
        assert status == 200 and b"MeshCat.Viewer" in body and b'src="main.min.js"' in body
        status, js = _get(server.url + "main.min.js")
        assert status == 200 and js == viewer.page.VIEWER_JS.read_bytes()
    assert _listening(server.port) == [] and not server.running


def test_foreign_hosts_and_origins_are_refused(scene2: viewer.Scene) -> None:
    import tornado.httpclient
    import tornado.websocket

    with viewer.ReplayServer(scene2, port=0) as server:
        assert _get(server.url, Host="attacker.example")[0] == 403  # DNS rebinding
        assert _get(server.url, Host=f"localhost:{server.port}")[0] == 200
        ws_url = f"ws://127.0.0.1:{server.port}/ws"

        expected = scene2.messages()

        async def connect(origin: str) -> tuple[list[bytes], bytes]:
            req = tornado.httpclient.HTTPRequest(ws_url, headers={"Origin": origin})
            conn = await tornado.websocket.websocket_connect(req)
            got = [await asyncio.wait_for(conn.read_message(), 5.0) for _ in expected]
            scene2.vis["probe"].set_object(mg.Sphere(0.01))  # live updates reach the page
            update = await asyncio.wait_for(conn.read_message(), 5.0)
            conn.close()
            scene2.vis["probe"].delete()
            return got, update

        with pytest.raises(tornado.httpclient.HTTPClientError, match="403"):
            asyncio.run(connect("http://attacker.example"))
        got, update = asyncio.run(connect(f"http://127.0.0.1:{server.port}"))
        assert got == expected  # the whole scene on connecting, animation last
        assert umsgpack.unpackb(update)["path"] == "/meshcat/probe"


def test_busy_port_is_reported() -> None:
    with socket.socket() as taken:
        taken.bind((viewer.HOST, 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(bt.InputError, match=rf"cannot listen on 127.0.0.1:{port}.*--port"):
            viewer.server._bind(port)
    with pytest.raises(bt.InputError, match="0..65535"):
        viewer.server._bind(70000)


def test_replay_never_waits_for_a_browser(scene2: viewer.Scene) -> None:
    start = time.monotonic()
    server = viewer.replay(scene2, port=0, serve_for=0.3)  # nobody ever connects
    assert time.monotonic() - start < 5.0
    assert not server.running and _listening(server.port) == []


def _session_members(sid: int) -> list[int]:
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid:  # fields after the name: state, ppid, pgrp, session
            members.append(int(stat.parent.name))
    return members


@pytest.mark.parametrize("ending", ["serve-for", "SIGINT", "SIGTERM", "SIGKILL"])
def test_view_command_serves_loopback_then_leaves_nothing(run_file: Path, ending: str) -> None:
    cmd = [sys.executable, "-m", "boundtrack.cli.main", "view", str(run_file), "--port", "0"]
    if ending == "serve-for":
        cmd += ["--serve-for", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line, (line, proc.stderr.read() if proc.poll() else "")
        port = int(line.split("http://127.0.0.1:")[1].split("/")[0])
        _assert_loopback_only(port)
        assert _get(f"http://127.0.0.1:{port}/")[0] == 200
        if ending != "serve-for":
            proc.send_signal(getattr(signal, ending))
        expected = -signal.SIGKILL if ending == "SIGKILL" else 0  # a kill cannot be caught
        assert proc.wait(timeout=15) == expected, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if ending in ("SIGINT", "SIGTERM"):
        assert "stopped" in proc.stdout.read()
    assert _listening(port) == []
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection((viewer.HOST, port), timeout=3.0)
    assert _session_members(proc.pid) == []  # no server process left behind


# ------------------------------------------------------------------------------------------
# command line


def test_view_html_command(run_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from boundtrack.cli.main import main

    out = tmp_path / "share" / "replay.html"
    assert main(["view", str(run_file), "--html", str(out), "--speed", "0.5", "--no-paths"]) == 0
    assert "wrote" in capsys.readouterr().out
    info = json.loads(out.read_text().split('id="boundtrack-info">')[1].split("</script>")[0])
    assert info["speed"] == 0.5 and info["paths"] is False
    assert info["duration"] == pytest.approx(6.0)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["view", "missing.npz"], "no such run file"),
        (["view", "{run}", "--html", "out.txt"], "ending in .html"),
        (["view", "{run}", "--robot", "no_such_arm", "--html", "x.html"], "no_such_arm"),
    ],
)
def test_view_command_errors(
    run_file: Path, args: list[str], needle: str, capsys: pytest.CaptureFixture,
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:
    from boundtrack.cli.main import main

    monkeypatch.chdir(tmp_path)
    assert main([a.format(run=run_file) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("boundtrack view: error:") and needle in err


@pytest.mark.parametrize("size", ["640", "640x", "10x10", "640x99999", "wide"])
def test_view_size_must_be_width_x_height(
    run_file: Path, size: str, capsys: pytest.CaptureFixture
) -> None:
    from boundtrack.cli.main import main

    with pytest.raises(SystemExit) as stop:
        main(["view", str(run_file), "--screenshot", "x.png", "--size", size])
    assert stop.value.code == 2
    assert "WIDTHxHEIGHT in pixels" in capsys.readouterr().err
    with pytest.raises(bt.InputError, match=r"\(width, height\) in whole pixels"):
        viewer.browser.check_size((0, 480))


def test_screenshot_without_playwright_names_the_viewer_extra(
    scene2: viewer.Scene, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "playwright.sync_api", None)  # import fails
    monkeypatch.setattr(viewer.browser, "CHROMIUM", sys.executable)
    with pytest.raises(MissingDependencyError, match=r"boundtrack\[viewer\]"):
        viewer.screenshot(scene2, tmp_path / "shot.png")
    assert not list(tmp_path.iterdir())  # the page made for the shot is removed too


def _readme_viewer_python() -> str:
    """The README's Viewer section's Python blocks, in order, as one script."""
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## Viewer\n", 1)[1].split("\n## ", 1)[0]
    blocks = [b.split("```", 1)[0] for b in section.split("```python\n")[1:]]
    assert len(blocks) >= 2, "the README's Viewer section lost its Python blocks"
    return "\n".join(blocks)


def test_readme_viewer_python_runs_as_written(run2: bt.Run, tmp_path: Path) -> None:
    """Written out, run, interrupted with Ctrl-C while it serves: it says so, goes on to the next
    block (which serves without blocking) and ends with status 0."""
    run2.save(tmp_path / "results" / "paper_2dof" / "runs" / "liu_zhu.npz")
    (tmp_path / "snippet.py").write_text(_readme_viewer_python(), encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "snippet.py"], cwd=tmp_path, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        line = proc.stdout.readline()
        assert "replay at http://127.0.0.1:" in line and "Ctrl-C" in line, proc.stderr.read()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    lines = out.splitlines()
    assert lines[0] == "boundtrack viewer: stopped", out  # the interrupt is reported, not lost
    assert any(ln.startswith("http://127.0.0.1:") for ln in lines[1:]), out  # the next block ran
    assert (tmp_path / "replay.html").stat().st_size > 100_000


def test_viewer_is_reachable_from_the_package() -> None:
    assert bt.viewer is viewer and bt.viewer.replay is viewer.replay
    with pytest.raises(AttributeError, match="no attribute 'vieweer'"):
        bt.vieweer  # noqa: B018


def test_plain_import_leaves_meshcat_out() -> None:
    code = "import sys, boundtrack; print('meshcat' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "False"


def test_viewer_error_is_in_the_one_hierarchy() -> None:
    from boundtrack.errors import ViewerError

    assert viewer.ViewerError is ViewerError and issubclass(ViewerError, bt.BoundtrackError)
    assert ViewerError.exit_status == 3


@pytest.mark.parametrize(
    ("required", "outcome"), [("0", "1 skipped"), ("1", "REQUIRE_BROWSER=1 but")]
)
def test_browser_tests_skip_or_fail_without_chromium(required: str, outcome: str) -> None:
    env = dict(os.environ, BOUNDTRACK_CHROMIUM="/nonexistent/chromium",
               BOUNDTRACK_REQUIRE_BROWSER=required)
    test = Path(__file__).with_name("test_browser.py")
    done = subprocess.run(
        [sys.executable, "-m", "pytest", f"{test}::test_screenshot_helper", "-q", "-rs",
         "-p", "no:cacheprovider"],
        env=env, capture_output=True, text=True, timeout=120,
    )
    assert outcome in done.stdout, done.stdout
    assert done.returncode == (1 if required == "1" else 0), done.stdout
    assert "/nonexistent/chromium not found" in done.stdout  # the reason is printed


PENDULUM = """<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
  <link name="arm">
    <inertial><origin xyz="0 0 -0.5"/><mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="0 0 -0.5"/><geometry><sphere radius="0.03"/></geometry></visual>
  </link>
  <joint name="swing" type="revolute">
    <parent link="base"/><child link="arm"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="20" velocity="5"/>
  </joint>
</robot>
"""


def test_a_one_joint_arm_draws_the_path_of_its_links_far_end(tmp_path: Path) -> None:
    # the arm's only body frame is on the joint's axis: its path would be one point
    urdf = tmp_path / "pendulum.urdf"
    urdf.write_text(PENDULUM)
    run = bt.default_experiment(bt.load_robot(urdf), duration=0.5).run()
    scene = viewer.build_scene(run)
    lines = {m["path"].rsplit("/", 1)[1]: m["object"] for m in _decoded(scene)
             if m["type"] == "set_object" and "/ee_paths/" in m["path"]}
    for key, q in (("actual", run.q[:, 0]), ("desired", run.q_des[:, 0])):
        attr = lines[key]["geometries"][0]["data"]["attributes"]["position"]
        pts = np.frombuffer(attr["array"].data, dtype=np.float32).reshape(-1, 3)
        # the sphere's centre, 0.5 m down the link, turned about x by q
        want = np.column_stack([np.zeros_like(q), 0.5 * np.sin(q), -0.5 * np.cos(q)])
        np.testing.assert_allclose(pts, want, atol=1e-6)
    assert "far end of 'arm', whose origin stays on its joint's axis" in html.unescape(scene.legend)


class _RecordingPage:
    """A browser page that records what the screenshot asks of it, in order."""

    def __init__(self, calls: list[str]) -> None:
        self.calls = calls

    def goto(self, url: str, timeout: float) -> None:
        self.calls.append("goto")

    def wait_for_function(self, js: str, timeout: float) -> None:
        self.calls.append("ready")

    def evaluate(self, js: str, *args: object) -> float:
        self.calls.append(js)
        return 3.0  # the replay's duration [s]

    def screenshot(self, path: str, type: str) -> None:  # noqa: A002 (Playwright's keyword)
        self.calls.append("screenshot")
        Path(path).write_bytes(b"png")

    def close(self) -> None:
        self.calls.append("close")


class _RecordingBrowser:
    def __init__(self) -> None:
        self.calls: list[str] = []

    def new_page(self, viewport: dict[str, int]) -> _RecordingPage:
        return _RecordingPage(self.calls)


def test_a_screenshot_collapses_the_control_panel_the_served_page_keeps_open(
        scene2: viewer.Scene, tmp_path: Path) -> None:
    # meshcat's panel, open on the page (it plays and scrubs the replay), covered the right
    # quarter of an 800x600 screenshot; the screenshot's own page closes it before the shot
    from boundtrack.viewer import browser as shots

    fake = _RecordingBrowser()
    shots.screenshot(scene2, tmp_path / "shot.png", browser=fake, size=(800, 600))
    calls = fake.calls
    assert shots.CLOSE_PANEL_JS in calls and "viewer.gui.close()" in shots.CLOSE_PANEL_JS
    assert calls.index(shots.CLOSE_PANEL_JS) < calls.index("screenshot")
    page = viewer.export_html(scene2, tmp_path / "replay.html").read_text()
    assert page.rstrip().endswith("viewer.gui.open();\n</script>\n</body>\n</html>")


def test_an_end_effector_frame_a_fixed_joint_shares_with_its_link(tmp_path, run2) -> None:
    """A fixed joint named like its child link gives Pinocchio two frames of that name (its
    lookup refused it as ambiguous): the paths follow the link's frame, the same points as the
    tool's on the arm as shipped."""
    text = (Path(__file__).resolve().parent.parent / "models" / "direct_drive_2dof.urdf"
            ).read_text()
    path = tmp_path / "same_names.urdf"
    path.write_text(text.replace('joint name="tool_joint"', 'joint name="tool"'))
    scene = viewer.build_scene(run2, robot=path, ee_frame="tool")
    lines = {m["path"].rsplit("/", 1)[1]: m["object"] for m in _decoded(scene)
             if m["type"] == "set_object" and "/ee_paths/" in m["path"]}
    attr = lines["actual"]["geometries"][0]["data"]["attributes"]["position"]
    pts = np.frombuffer(attr["array"].data, dtype=np.float32).reshape(-1, 3)
    np.testing.assert_allclose(pts[[0, -1]], _planar(run2.q[[0, -1]], L2), atol=1e-6)
