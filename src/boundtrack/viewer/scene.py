"""Replay a run in the browser on meshcat: the arm at q(t), a translucent ghost at q_d(t), and the
actual and desired end-effector paths, as a meshcat animation the page plays, pauses and scrubs.

Two ways to see a run:

- :func:`export_html` writes one self-contained HTML page (meshcat's viewer script and the scene
  inline, no network needed) for sharing and supplementary material;
- :func:`replay` serves the same scene live at ``http://127.0.0.1:PORT/`` until Ctrl-C.

Serving, and why boundtrack does not start meshcat's own server: that server
(``meshcat.servers.zmqserver``) listens on every network interface, without authentication, and
is a separate process that stays behind when its parent is killed. boundtrack instead records the
meshcat commands (a :class:`meshcat.Visualizer` whose window keeps the scene, see
:class:`SceneRecorder`) and serves them itself with tornado, on a socket bound to 127.0.0.1 only,
from a thread of the calling process. So there is no server process to orphan: the port is
released when the command ends, on Ctrl-C (SIGINT) and on SIGTERM, and a killed process takes its
server with it. Nothing waits for a browser: the page gets the whole scene whenever it connects.
Requests whose ``Host`` header is not ``127.0.0.1:PORT``/``localhost:PORT`` are refused (no DNS
rebinding), as are WebSocket connections from another origin.

Geometry comes from the robot's Pinocchio visual model (``load_visuals=True``): meshes as parsed
by Pinocchio (``package://`` paths resolved, mesh scale applied), boxes, cylinders, spheres,
capsules and cones as meshcat primitives. Times: playback time = (t - t_0) / speed [s], so the
default speed 1 is real time.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import html as _html
import json
import os
import signal
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import pinocchio as pin
import umsgpack

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as mg
    from meshcat.animation import Animation

from .._io import atomic_path, write_text_atomic
from ..errors import BoundtrackError, InputError, MissingDependencyError, ModelError
from ..robot import Robot
from ..run import Run, load_run

#: The only address the live viewer listens on.
HOST = "127.0.0.1"
#: First port tried when none is given (meshcat's own default); busy ports move on by one.
DEFAULT_PORT = 7000
PORT_ATTEMPTS = 100
#: Scene node (under meshcat's ``/meshcat``) holding everything a replay draws.
ROOT = "boundtrack"
#: Playback frames per second [1/s] of the animation, by default.
DEFAULT_FPS = 30.0
#: Most animation frames one replay holds (lower ``fps`` or raise ``speed`` beyond it).
MAX_FRAMES = 20_000
#: Most points drawn per end-effector path.
MAX_PATH_POINTS = 4_000
#: Colours (0xRRGGBB) and opacity of what a replay draws besides the arm's own materials.
GHOST_COLOR, GHOST_OPACITY = 0x2CA02C, 0.35
ACTUAL_PATH_COLOR, DESIRED_PATH_COLOR = 0xD62728, 0x2CA02C
#: Debian's Chromium (or $BOUNDTRACK_CHROMIUM), and the flags it needs headless: as root, WebGL
#: through SwiftShader, no calls to the network.
CHROMIUM = os.environ.get("BOUNDTRACK_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)

_VIEWER_JS = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
# Pinocchio's default meshColor when the URDF gives no <material>.
_NO_MATERIAL_GREY = (0.9, 0.9, 0.9, 1.0)
_ARM_GREY = 0x9DA3AD
# How far right of the motion's centre the camera looks, per metre of camera distance.
_SIDE_SHIFT = 0.15
# three.js cylinders and cones run along y; Pinocchio's (coal's) along z.
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


class ViewerError(BoundtrackError):
    """The viewer could not serve or render a scene (exit status 3)."""


# --------------------------------------------------------------------------------------------
# The scene: meshcat commands kept in a tree, as meshcat's server keeps them


@dataclass
class _Node:
    object: bytes | None = None
    transform: bytes | None = None
    properties: dict[str, bytes] = field(default_factory=dict)
    children: dict[str, _Node] = field(default_factory=dict)

    def find(self, path: Sequence[str]) -> _Node:
        node = self
        for name in path:
            node = node.children.setdefault(name, _Node())
        return node

    def walk(self) -> Iterator[_Node]:
        yield self
        for child in self.children.values():
            yield from child.walk()


class SceneRecorder:
    """A meshcat window that keeps the scene instead of sending it to a meshcat server.

    ``meshcat.Visualizer(window=SceneRecorder())`` accepts every drawing command; the recorder
    keeps the latest object, transform and properties of each path, and the animation, as the
    packed (msgpack) messages meshcat's browser viewer reads. :meth:`messages` gives them parents
    first and the animation last (it refers to objects by path, so they must exist before it).
    Listeners (the live server) receive each command as it arrives.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._root = _Node()
        self._animation: bytes | None = None
        self._listeners: list[Callable[[bytes], None]] = []
        self.web_url = ""  # read by meshcat.Visualizer.url()

    def send(self, command: Any) -> None:
        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [p for p in str(data.get("path", "")).split("/") if p]
        with self._lock:
            if kind == "set_object":
                node = self._root.find(path)
                node.object = packed
                node.properties.clear()
            elif kind == "set_transform":
                self._root.find(path).transform = packed
            elif kind == "set_property":
                self._root.find(path).properties[str(data["property"])] = packed
            elif kind == "set_animation":
                self._animation = packed
            elif kind == "delete":
                if path:
                    self._root.find(path[:-1]).children.pop(path[-1], None)
                else:
                    self._root, self._animation = _Node(), None
            else:
                raise ViewerError(f"meshcat command {kind!r} cannot be recorded in a scene")
            listeners = list(self._listeners)
        for listener in listeners:
            listener(packed)

    def messages(self) -> list[bytes]:
        """The packed commands that rebuild the scene in a fresh browser viewer."""
        with self._lock:
            out: list[bytes] = []
            for node in self._root.walk():
                if node.object is not None:
                    out.append(node.object)
                out.extend(node.properties.values())
                if node.transform is not None:
                    out.append(node.transform)
            if self._animation is not None:
                out.append(self._animation)
            return out

    def add_listener(self, listener: Callable[[bytes], None]) -> None:
        with self._lock:
            self._listeners.append(listener)

    def remove_listener(self, listener: Callable[[bytes], None]) -> None:
        with self._lock:
            if listener in self._listeners:
                self._listeners.remove(listener)

    def get_scene(self) -> str:
        """The scene as one self-contained HTML page (``Visualizer.static_html()`` calls this)."""
        return _page(self.messages(), title="meshcat scene", legend="", live=False)

    def wait(self) -> str:
        """Return at once: a recorded scene never waits for a browser to connect."""
        return "ok"

    def open(self) -> SceneRecorder:
        return self

    def close(self) -> None:
        """Nothing to close: a recorded scene holds no connection (``Visualizer.close()``)."""


# --------------------------------------------------------------------------------------------
# Robot geometry -> meshcat objects


def _rgb(color: Sequence[float]) -> int:
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in color[:3])
    return (r << 16) | (g << 8) | b


def _capsule(radius: float, length: float, n: int = 24) -> mg.TriangularMeshGeometry:
    """A capsule along z: a cylinder of ``length`` [m] capped by two half-spheres of ``radius``."""
    rings = []
    half = n // 4
    for k in range(half + 1):  # top cap, from the pole down to the equator
        a = 0.5 * np.pi * (1 - k / half)
        rings.append((radius * np.cos(a), 0.5 * length + radius * np.sin(a)))
    for k in range(half + 1):  # bottom cap, from the equator down to the pole
        a = 0.5 * np.pi * k / half
        rings.append((radius * np.cos(a), -0.5 * length - radius * np.sin(a)))
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    verts = np.array([[r * np.cos(p), r * np.sin(p), z] for r, z in rings for p in phi])
    faces = []
    for i in range(len(rings) - 1):
        for j in range(n):
            a, b = i * n + j, i * n + (j + 1) % n
            c, d = a + n, b + n
            faces += [[a, c, b], [b, c, d]]
    return mg.TriangularMeshGeometry(verts, np.array(faces))


def _mesh_arrays(geom: Any, kind: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices, triangles) of a coal BVH mesh or convex polytope; None if it has none."""
    if kind == "bvh":
        if geom.num_tris == 0:
            return None
        verts = np.asarray(geom.vertices(), dtype=float)
        tris = np.array([[t[0], t[1], t[2]] for t in map(geom.tri_indices, range(geom.num_tris))])
        return verts, tris
    if kind == "convex":
        verts = np.asarray(geom.points(), dtype=float)
        tris = []
        for k in range(geom.num_polygons):
            poly = geom.polygons(k)
            idx = [poly[i] for i in range(poly.size())]
            tris += [[idx[0], idx[i], idx[i + 1]] for i in range(1, len(idx) - 1)]
        return (verts, np.array(tris)) if tris else None
    return None


def geometry_to_meshcat(obj: pin.GeometryObject) -> tuple[Any, np.ndarray] | None:
    """The meshcat geometry of a Pinocchio geometry object, and its fixed placement [4x4] in the
    object's frame (axis changes for cylinders and cones, scale for meshes read from file).

    None when the shape cannot be drawn (a plane, a half-space, an octree).
    """
    try:
        import coal
    except ImportError:  # pragma: no cover - coal comes with Pinocchio's wheels
        coal = None
    g = obj.geometry
    eye = np.eye(4)
    if coal is not None:
        if isinstance(g, coal.Box):
            return mg.Box((2.0 * np.asarray(g.halfSide)).tolist()), eye
        if isinstance(g, coal.Sphere):
            return mg.Sphere(float(g.radius)), eye
        if isinstance(g, coal.Ellipsoid):
            return mg.Ellipsoid(np.asarray(g.radii).tolist()), eye
        if isinstance(g, coal.Cylinder):
            return mg.Cylinder(2.0 * g.halfLength, radius=float(g.radius)), _Y_TO_Z
        if isinstance(g, coal.Cone):
            shape = mg.Cylinder(2.0 * g.halfLength, radiusTop=0.0, radiusBottom=float(g.radius))
            return shape, _Y_TO_Z
        if isinstance(g, coal.Capsule):
            return _capsule(float(g.radius), 2.0 * g.halfLength), eye
        kind = (
            "bvh"
            if isinstance(g, coal.BVHModelBase)
            else "convex"
            if isinstance(g, coal.ConvexBase)
            else ""
        )
        arrays = _mesh_arrays(g, kind)
        if arrays is not None:  # Pinocchio's parsed mesh: package:// resolved, scale applied
            return mg.TriangularMeshGeometry(*arrays), eye
    mesh = str(obj.meshPath)
    fmt = Path(mesh).suffix.lower().lstrip(".")
    if mesh and fmt in ("stl", "obj", "dae") and Path(mesh).is_file():
        if fmt == "stl":
            shape = mg.StlMeshGeometry.from_file(mesh)
        else:
            shape = mg.MeshGeometry(Path(mesh).read_text(encoding="utf-8", errors="replace"), fmt)
        scaled = np.diag([*np.asarray(obj.meshScale, dtype=float), 1.0])
        return shape, scaled
    return None


def _materials(obj: pin.GeometryObject) -> tuple[mg.Material, mg.Material]:
    """(material of the arm, material of the ghost) for one geometry object."""
    color = tuple(float(c) for c in obj.meshColor)
    no_material = not obj.overrideMaterial and np.allclose(color, _NO_MATERIAL_GREY)
    rgb = _ARM_GREY if no_material else _rgb(color)
    # side=0: front faces only (three.js FrontSide); meshes' inner faces would otherwise speckle
    arm = mg.MeshPhongMaterial(color=rgb, opacity=color[3] if not no_material else 1.0, side=0)
    # The ghost is drawn a little behind in depth, so where it coincides with the arm (good
    # tracking) the arm's own surface shows, and the ghost only where the two differ.
    ghost = mg.MeshPhongMaterial(
        color=GHOST_COLOR,
        side=0,
        opacity=GHOST_OPACITY,
        transparent=True,
        depthWrite=False,
        polygonOffset=True,
        polygonOffsetFactor=2.0,
        polygonOffsetUnits=4.0,
    )
    return arm, ghost


# --------------------------------------------------------------------------------------------
# The robot of a run


def robot_for_run(
    run: Run,
    robot: Robot | str | os.PathLike[str] | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] | None = None,
) -> Robot:
    """The run's robot with its visual geometry.

    ``robot`` overrides the run's (a :class:`Robot`, a known name or a URDF path). Otherwise the
    run's ``metadata["robot_source"]`` URDF is tried first (the file the run was made with), then
    its ``metadata["robot"]`` name (known arms bring their mesh folders and locked joints); the
    run's ``locked_joints`` and ``package_dirs`` are used when it records them. The first robot
    whose joints match the run's wins. ``package_dirs`` adds folders searched for ``package://``
    meshes.
    """
    from ..robot import load_robot, load_urdf

    meta: dict[str, Any] = dict(run.metadata)
    kwargs: dict[str, Any] = {"load_visuals": True}
    if meta.get("locked_joints"):
        kwargs["locked_joints"] = {str(k): float(v) for k, v in meta["locked_joints"].items()}
    dirs = [str(d) for d in (meta.get("package_dirs") or [])] + [
        str(d) for d in (package_dirs or [])
    ]
    if dirs:
        kwargs["package_dirs"] = dirs

    candidates: list[tuple[str, Callable[[], Robot]]] = []
    problems: list[str] = []
    if isinstance(robot, Robot):
        given = robot
        if given.visual_model is not None:
            candidates.append((given.name, lambda: given))
        else:
            kw = dict(kwargs, locked_joints=given.locked_joints or None)
            kw["package_dirs"] = list(given.package_dirs) + dirs or None
            candidates.append(
                (given.source, lambda: load_urdf(Path(given.source), name=given.name, **kw))
            )
    elif robot is not None:
        spec = robot
        candidates.append((str(spec), lambda: load_robot(spec, **kwargs)))
    else:
        source, name = str(meta.get("robot_source") or ""), str(meta.get("robot") or "")
        if source and Path(source).is_file():
            candidates.append((source, lambda: load_urdf(Path(source), name=name or None,
                                                         **kwargs)))
        elif source:
            problems.append(f"the run's URDF {source} does not exist here")
        if name:
            candidates.append((name, lambda: load_robot(name, **kwargs)))
    if not candidates:
        raise ModelError(
            "the run names no robot (metadata has no 'robot' or 'robot_source'); pass the robot: "
            "robot=... (CLI: --robot NAME_OR_URDF)"
        )
    for label, load in candidates:
        try:
            found = load()
            _check_joints(run, found)
        except BoundtrackError as exc:
            problems.append(f"{label}: {exc}")
            continue
        return found
    raise ModelError(
        "the run's robot could not be loaded with its visual geometry: "
        + "; ".join(problems)
        + ". Pass the robot (CLI: --robot NAME_OR_URDF) and the folders of its package:// meshes "
        "(CLI: --package-dir DIR)"
    )


def _check_joints(run: Run, robot: Robot) -> None:
    if run.dof != robot.nv:
        raise ModelError(
            f"the run has {run.dof} joints but robot {robot.name!r} has {robot.nv} "
            f"({', '.join(robot.joint_names)})"
        )
    names = run.metadata.get("joint_names")
    if isinstance(names, list) and names and names != list(robot.joint_names):
        raise ModelError(
            f"the run's joints {', '.join(map(str, names))} are not robot {robot.name!r}'s "
            f"({', '.join(robot.joint_names)})"
        )


def end_effector_frame(robot: Robot) -> str:
    """The default end-effector frame: the last body frame on the last joint of the chain."""
    model = robot.model
    last = model.njoints - 1
    bodies = [
        f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == last
    ]
    if bodies:
        return bodies[-1]
    return model.names[last]


# --------------------------------------------------------------------------------------------
# Building the replay


@dataclass
class Scene:
    """A run as a meshcat scene: the visualizer holding it and what it shows.

    ``duration`` [s] is the playback length ((t_end - t_0) / speed), ``fps`` [1/s] the playback
    frame rate of the animation, ``frames`` its number of key frames. ``vis`` is a
    :class:`meshcat.Visualizer`: objects drawn through it join the scene (and reach open pages
    while a :class:`ReplayServer` serves it). ``center`` [m] is the centre of the motion,
    ``target`` [m] the world point the camera looks at, ``camera`` [m] the camera's position
    relative to ``target``.
    """

    vis: meshcat.Visualizer
    recorder: SceneRecorder
    robot: Robot
    title: str
    legend: str
    duration: float
    speed: float
    fps: float
    frames: int
    ee_frame: str
    geometry: list[str]
    ghost: bool
    paths: bool
    center: np.ndarray
    target: np.ndarray
    camera: np.ndarray

    def messages(self) -> list[bytes]:
        return self.recorder.messages()

    def html(self) -> str:
        """One self-contained HTML page holding the viewer script and the scene."""
        return _page(self.messages(), self.title, self.legend, live=False, meta=self.info())

    def info(self) -> dict[str, object]:
        """What the page exposes as ``window.boundtrack`` (SI units)."""
        return {
            "robot": self.robot.name,
            "duration": self.duration,
            "speed": self.speed,
            "fps": self.fps,
            "frames": self.frames,
            "ee_frame": self.ee_frame,
            "geometry": self.geometry,
            "ghost": self.ghost,
            "paths": self.paths,
            "root": ["meshcat", ROOT],
        }


def _positive(value: float, what: str, unit: str) -> float:
    x = float(value)
    if not (np.isfinite(x) and x > 0):
        raise InputError(f"{what} must be a positive number {unit}, got {value!r}")
    return x


def _playback_times(run: Run, speed: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(key frame numbers, run times [s]) of the animation: frame k plays at k / fps seconds."""
    play = run.duration / speed
    n = int(np.floor(play * fps + 1e-9))
    frames = np.arange(n + 1, dtype=float)
    if play * fps - n > 1e-6:
        frames = np.append(frames, play * fps)  # the last sample, between two frames
    if frames.size > MAX_FRAMES:
        raise InputError(
            f"the replay would hold {frames.size} animation frames ({run.duration:g} s at speed "
            f"{speed:g}, {fps:g} frames/s); the limit is {MAX_FRAMES}: lower fps or raise speed"
        )
    return frames, run.t[0] + speed * frames / fps


def _interpolate(t: np.ndarray, tq: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(tq, t, values[:, j]) for j in range(values.shape[1])])


def _caption(run: Run, robot: Robot, speed: float, ghost: bool, paths: bool) -> str:
    meta = run.metadata
    ctrl = meta.get("controller")
    ctrl_name = ctrl.get("name") if isinstance(ctrl, dict) else ctrl
    head = f"<b>{_html.escape(robot.name)}</b>"
    if ctrl_name:
        head += f" &middot; controller {_html.escape(str(ctrl_name))}"
    head += f" &middot; {run.duration:g} s"
    head += " (real time)" if speed == 1.0 else f" at {speed:g}&times; speed"
    parts = [head, "solid arm: actual q(t)"]
    if ghost:
        parts.append(
            f'<span class="sw" style="background:#{GHOST_COLOR:06x};opacity:.5"></span>'
            "translucent arm: desired q<sub>d</sub>(t)"
        )
    if paths:
        parts.append(
            f'<span class="sw" style="background:#{ACTUAL_PATH_COLOR:06x}"></span>actual and '
            f'<span class="sw" style="background:#{DESIRED_PATH_COLOR:06x}"></span>desired '
            "end-effector paths"
        )
    lines = [" &middot; ".join(parts[:1]), " &middot; ".join(parts[1:])]
    lines.append("Controls: Animations &rsaquo; default &rsaquo; play, pause, reset, time (scrub)")
    if not run.success:
        lines.append(f"<b>run stopped early</b>: {_html.escape(run.message)}")
    return "<br>".join(lines)


def build_scene(
    run: Run | str | os.PathLike[str],
    *,
    robot: Robot | str | os.PathLike[str] | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] | None = None,
    speed: float = 1.0,
    fps: float = DEFAULT_FPS,
    ghost: bool = True,
    paths: bool = True,
    ee_frame: str | None = None,
    camera: Sequence[float] | None = None,
    autoplay: bool = True,
) -> Scene:
    """The meshcat scene of a run: the arm animated at q(t), the ghost at q_d(t), the paths.

    ``speed`` is run seconds per playback second (1 = real time); ``fps`` [1/s] the animation's
    frame rate (joint angles are interpolated linearly between the run's samples). ``ghost`` draws
    the arm at q_d(t) translucent, ``paths`` the actual and desired paths of ``ee_frame`` (default:
    :func:`end_effector_frame`). ``camera`` is the camera position [m] relative to the centre of
    the motion (default: along the normal of the motion's plane for a planar arm, else from the
    front right, far enough to see every link).
    """
    if not isinstance(run, Run):
        run = load_run(run)
    speed = _positive(speed, "speed", "(run seconds per playback second)")
    fps = _positive(fps, "fps", "[frames/s]")
    if run.t.size < 2 or not run.duration > 0:
        raise InputError("the run has fewer than two samples in time; there is nothing to replay")
    bad = ~np.all(np.isfinite(run.q), axis=1)
    if bad.any():
        raise InputError(
            f"the run's joint angles q are not finite from t = {run.t[np.argmax(bad)]:g} s on; "
            "it cannot be replayed"
        )
    has_desired = bool(np.all(np.isfinite(run.q_des)))
    ghost = bool(ghost and has_desired)
    robot = robot_for_run(run, robot, package_dirs)
    model, vmodel = robot.model, robot.visual_model
    assert vmodel is not None  # robot_for_run loads visuals
    if ee_frame is None:
        ee_frame = end_effector_frame(robot)
    if not model.existFrame(ee_frame):
        names = ", ".join(f.name for f in model.frames)
        raise InputError(f"robot {robot.name!r} has no frame {ee_frame!r}; frames: {names}")
    fid = model.getFrameId(ee_frame)

    shapes: list[tuple[str, pin.GeometryObject, Any, np.ndarray]] = []
    skipped: list[str] = []
    for obj in vmodel.geometryObjects:
        converted = geometry_to_meshcat(obj)
        if converted is None:
            skipped.append(f"{obj.name} ({type(obj.geometry).__name__})")
            continue
        shapes.append((obj.name.replace("/", "_"), obj, *converted))
    if skipped:
        warnings.warn(
            f"robot {robot.name!r}: visual geometry not drawn: {', '.join(skipped)}", stacklevel=2
        )
    if not shapes:
        raise ModelError(
            f"robot {robot.name!r} has no visual geometry to draw (its URDF's <visual> elements); "
            "add <visual> geometry to the links"
        )

    frames, t_frames = _playback_times(run, speed, fps)
    data, gdata = model.createData(), pin.GeometryData(vmodel)
    gid = [vmodel.getGeometryId(obj.name) for _, obj, _, _ in shapes]

    def placements(theta: np.ndarray) -> list[np.ndarray]:
        q = robot.configuration(theta)
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, vmodel, gdata)
        return [gdata.oMg[i].homogeneous.copy() for i in gid]

    def ee_path(theta: np.ndarray) -> np.ndarray:
        out = np.empty((theta.shape[0], 3))
        for k, th in enumerate(theta):
            pin.framesForwardKinematics(model, data, robot.configuration(th))
            out[k] = data.oMf[fid].translation
        return out

    arms = {"actual": _interpolate(run.t, t_frames, run.q)}
    if ghost:
        arms["desired"] = _interpolate(run.t, t_frames, run.q_des)
    poses = {key: [placements(th) for th in theta] for key, theta in arms.items()}
    idx = np.unique(np.linspace(0, run.t.size - 1, min(run.t.size, MAX_PATH_POINTS)).astype(int))
    ee = {"actual": ee_path(run.q[idx])}
    if paths and has_desired:
        ee["desired"] = ee_path(run.q_des[idx])
    paths = bool(paths)

    # Frame the motion: centre of every geometry origin and end-effector point, radius around it.
    points = np.vstack(
        [M[:3, 3] for pose in poses.values() for frame in pose for M in frame] + list(ee.values())
    )
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = max(float(np.max(np.linalg.norm(points - center, axis=1))), 0.1)
    if camera is None:
        cam = _view_direction(points - center) * (1.5 * radius + 0.1)
    else:
        cam = np.asarray(camera, dtype=float).reshape(3)
        if not np.all(np.isfinite(cam)) or np.linalg.norm(cam) == 0:
            raise InputError(f"camera must be a finite, non-zero position [m], got {camera!r}")

    recorder = SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    # The camera looks at the origin (meshcat 0.3.2 cannot move its target): the scene is moved
    # so that the motion's centre sits a little left of it, clear of the controls panel on the
    # page's right; grid and axes move along.
    target = center + _SIDE_SHIFT * np.linalg.norm(cam) * _right_of(cam)
    shift = np.eye(4)
    shift[:3, 3] = -target
    vis.set_transform(shift)
    vis["/Grid"].set_transform(shift)
    vis["/Axes"].set_transform(shift)
    # The camera sits under a node turned +90 deg about x: its local (x, y, z) is world (x, z, -y).
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(cam[0]), float(cam[2]), float(-cam[1])]
    )
    root = vis[ROOT]
    for key, pose in poses.items():
        for k, (name, obj, shape, intrinsic) in enumerate(shapes):
            arm_mat, ghost_mat = _materials(obj)
            node = root[key][name]
            node["shape"].set_object(shape, arm_mat if key == "actual" else ghost_mat)
            node["shape"].set_transform(intrinsic)
            node.set_transform(pose[0][k])
    if paths:
        for key, pts in ee.items():
            color = ACTUAL_PATH_COLOR if key == "actual" else DESIRED_PATH_COLOR
            line = mg.PointsGeometry(pts.T.astype(np.float32))
            root["ee_paths"][key].set_object(mg.Line(line, mg.LineBasicMaterial(color=color)))

    anim = Animation(default_framerate=fps)
    for f_idx, frame_no in enumerate(frames):
        number = int(frame_no) if float(frame_no).is_integer() else float(frame_no)
        with anim.at_frame(vis, number) as frame:
            for key, pose in poses.items():
                for k, (name, _, _, _) in enumerate(shapes):
                    frame[ROOT][key][name].set_transform(pose[f_idx][k])
    vis.set_animation(anim, play=autoplay, repetitions=1)

    title = f"boundtrack replay: {robot.name}"
    return Scene(
        vis=vis,
        recorder=recorder,
        robot=robot,
        title=title,
        legend=_caption(run, robot, speed, ghost, paths),
        duration=run.duration / speed,
        speed=speed,
        fps=fps,
        frames=int(frames.size),
        ee_frame=ee_frame,
        geometry=[name for name, *_ in shapes],
        ghost=ghost,
        paths=paths,
        center=center,
        target=target,
        camera=cam,
    )


def _right_of(camera: np.ndarray) -> np.ndarray:
    """Unit vector pointing right in a view from ``camera`` toward the origin, z up."""
    forward = -camera / np.linalg.norm(camera)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    n = np.linalg.norm(right)
    return right / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


def _view_direction(points: np.ndarray) -> np.ndarray:
    """Unit vector from the centre of the motion toward the camera.

    A planar motion is seen along the plane's normal (from the -y or +x side), raised by
    ~17 deg when the plane is vertical; any other motion from the front right, a little above.
    """
    _, s, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    if s[0] > 0 and s[-1] < 0.05 * s[0]:
        n = vt[-1] / np.linalg.norm(vt[-1])
        k = int(np.argmax(np.abs(n)))
        if k == 2:
            return n if n[2] > 0 else -n  # a horizontal plane: from above
        n = n if (n[1] < 0 if k == 1 else n[0] > 0) else -n
        d = n + np.array([0.0, 0.0, 0.3])
        return d / np.linalg.norm(d)
    d = np.array([1.0, -1.2, 0.7])
    return d / np.linalg.norm(d)


def _scene(run: Run | Scene | str | os.PathLike[str], options: dict[str, Any]) -> Scene:
    if isinstance(run, Scene):
        if options:
            raise InputError(
                f"scene options ({', '.join(sorted(options))}) apply when building a scene from "
                "a run; pass the run instead of the Scene"
            )
        return run
    return build_scene(run, **options)


# --------------------------------------------------------------------------------------------
# HTML


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#boundtrack-legend {{ position: absolute; left: 8px; bottom: 8px; max-width: 62vw;
  padding: 6px 10px; background: rgba(255, 255, 255, 0.85); border-radius: 4px; color: #222;
  font-size: 13px; line-height: 1.45; pointer-events: none; }}
#boundtrack-legend .sw {{ display: inline-block; width: 11px; height: 11px; margin: 0 4px 0 0;
  vertical-align: -1px; border-radius: 2px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="boundtrack-legend">{legend}</div>
<script type="application/json" id="boundtrack-info">{info}</script>
{viewer_script}
<script>
window.boundtrack = JSON.parse(document.getElementById("boundtrack-info").textContent);
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{loader}
viewer.gui.open();
</script>
</body>
</html>
"""

_EMBEDDED_LOADER = """(function () {
  var lines = document.getElementById("boundtrack-scene").textContent.split("\\n");
  for (var i = 0; i < lines.length; i++) {
    if (!lines[i]) continue;
    var text = atob(lines[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) bytes[j] = text.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }
})();"""

_LIVE_LOADER = 'viewer.connect("ws://" + location.host + "/ws");'


def _script_safe(text: str) -> str:
    """Text that may sit inside a <script> element without ending it."""
    return text.replace("</", "<\\/")


def _page(
    messages: Sequence[bytes],
    title: str,
    legend: str,
    live: bool,
    meta: dict[str, object] | None = None,
) -> str:
    if live:
        viewer_script = '<script src="main.min.js"></script>'
        loader = _LIVE_LOADER
    else:
        js = _VIEWER_JS.read_text(encoding="utf-8")
        scene = "\n".join(base64.b64encode(m).decode("ascii") for m in messages)
        viewer_script = (
            f"<script>{_script_safe(js)}</script>\n"
            f'<script type="application/octet-stream" id="boundtrack-scene">\n{scene}\n</script>'
        )
        loader = _EMBEDDED_LOADER
    return _PAGE.format(
        title=_html.escape(title),
        legend=legend,
        info=_script_safe(json.dumps(meta or {})),
        viewer_script=viewer_script,
        loader=loader,
    )


def export_html(
    run: Run | Scene | str | os.PathLike[str], path: str | os.PathLike[str], **options: Any
) -> Path:
    """Write the replay of ``run`` as one self-contained HTML file (works offline); return it.

    The file is written atomically (a temporary file, then one rename). ``options`` are those of
    :func:`build_scene`.
    """
    target = Path(path)
    if target.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"{target}: the replay is an HTML page; use a name ending in .html")
    scene = _scene(run, options)
    return write_text_atomic(target, scene.html())


# --------------------------------------------------------------------------------------------
# Live server (127.0.0.1 only, in a thread of this process)


def _bind(port: int | None) -> list[socket.socket]:
    from tornado.netutil import bind_sockets

    if port is not None and not (isinstance(port, int) and 0 <= port <= 65535):
        raise InputError(f"port must be an integer in 0..65535 (0: any free port), got {port!r}")
    candidates = [port] if port is not None else range(DEFAULT_PORT, DEFAULT_PORT + PORT_ATTEMPTS)
    last: OSError | None = None
    for p in candidates:
        try:
            return bind_sockets(p, address=HOST, family=socket.AF_INET)
        except OSError as exc:
            last = exc
    if port is not None:
        raise InputError(
            f"cannot listen on {HOST}:{port} ({last}); choose another port (--port N, or --port 0 "
            "for any free one)"
        )
    raise InputError(
        f"no free port on {HOST} in {DEFAULT_PORT}..{DEFAULT_PORT + PORT_ATTEMPTS - 1} ({last}); "
        "pass a port (--port N, or --port 0 for any free one)"
    )


def _handlers() -> tuple[type, type, type]:
    import tornado.web
    import tornado.websocket

    class Guard:
        """Refuse requests addressed to another host name (DNS rebinding)."""

        server: ReplayServer

        def initialize(self, server: ReplayServer) -> None:
            self.server = server

        def prepare(self) -> None:
            if self.request.host.lower() not in self.server.allowed_hosts:  # type: ignore[attr-defined]
                raise tornado.web.HTTPError(403, reason="use http://127.0.0.1:PORT/")

        def set_default_headers(self) -> None:
            self.set_header("Cache-Control", "no-store")  # type: ignore[attr-defined]
            self.set_header("X-Content-Type-Options", "nosniff")  # type: ignore[attr-defined]

    class Page(Guard, tornado.web.RequestHandler):
        def get(self) -> None:
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.write(self.server.page)

    class Script(Guard, tornado.web.RequestHandler):
        def get(self) -> None:
            self.set_header("Content-Type", "application/javascript; charset=utf-8")
            self.write(self.server.viewer_js)

    class SceneSocket(Guard, tornado.websocket.WebSocketHandler):
        def check_origin(self, origin: str) -> bool:
            return origin.lower() in self.server.allowed_origins

        def open(self, *args: str, **kwargs: str) -> None:
            self.server._clients.add(self)
            for message in self.server.scene.messages():
                self.write_message(message, binary=True)

        def on_message(self, message: str | bytes) -> None:
            pass  # the page only answers image captures, which a replay never asks for

        def on_close(self) -> None:
            self.server._clients.discard(self)

    return Page, Script, SceneSocket


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """While inside, SIGINT and SIGTERM raise KeyboardInterrupt (main thread only).

    SIGINT is set even when the process started with it ignored (a shell's background job), so
    Ctrl-C or ``kill -INT`` always stops the viewer; the previous handlers come back on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_term(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = {
        signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
        signal.SIGTERM: signal.signal(signal.SIGTERM, on_term),
    }
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


class ReplayServer:
    """Serves a :class:`Scene` at ``http://127.0.0.1:PORT/`` from a thread until :meth:`close`.

    The socket is bound to 127.0.0.1 only. ``port=None`` tries 7000, 7001, ...; ``port=0`` takes
    any free port. Use as a context manager, or call :meth:`serve` to block until Ctrl-C.
    """

    def __init__(self, scene: Scene, port: int | None = None) -> None:
        self.scene = scene
        sockets = _bind(port)
        self.host = HOST
        self.port = int(sockets[0].getsockname()[1])
        self.url = f"http://{HOST}:{self.port}/"
        self.allowed_hosts = {f"{HOST}:{self.port}", f"localhost:{self.port}"}
        self.allowed_origins = {f"http://{h}" for h in self.allowed_hosts}
        self.page = _page([], scene.title, scene.legend, live=True, meta=scene.info())
        self.viewer_js = _VIEWER_JS.read_bytes()
        self._clients: set[Any] = set()
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(
            target=self._run, args=(sockets,), name=f"boundtrack-viewer-{self.port}", daemon=True
        )
        self._thread.start()
        if not self._ready.wait(10.0) or self._error is not None:
            self.close()
            for s in sockets:
                s.close()
            raise ViewerError(f"the viewer could not start on {self.url}: {self._error}")
        scene.recorder.web_url = self.url
        scene.recorder.add_listener(self._forward)

    # server thread ------------------------------------------------------------------------
    def _run(self, sockets: list[socket.socket]) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._serve(sockets))
        except BaseException as exc:  # reported to the constructor, or ends the thread
            self._error = exc
            self._ready.set()
        finally:
            for s in sockets:
                s.close()
            self._loop.close()

    async def _serve(self, sockets: list[socket.socket]) -> None:
        import tornado.httpserver
        import tornado.web

        page, script, ws = _handlers()
        app = tornado.web.Application(
            [
                (r"/", page, {"server": self}),
                (r"/main\.min\.js", script, {"server": self}),
                (r"/ws", ws, {"server": self}),
            ],
            log_function=lambda handler: None,
            websocket_max_message_size=1 << 20,
        )
        http = tornado.httpserver.HTTPServer(app)
        self._stop = asyncio.Event()
        http.add_sockets(sockets)
        self._ready.set()
        try:
            await self._stop.wait()
        finally:
            http.stop()  # closes the listening sockets
            for client in list(self._clients):
                client.close()
            try:
                await asyncio.wait_for(http.close_all_connections(), 2.0)
            except TimeoutError:
                pass

    def _broadcast(self, message: bytes) -> None:
        for client in list(self._clients):
            client.write_message(message, binary=True)

    def _forward(self, message: bytes) -> None:
        try:
            self._loop.call_soon_threadsafe(self._broadcast, message)
        except RuntimeError:  # the loop is closed: the server has stopped
            pass

    # caller's side ------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._thread.is_alive() and not self._closed

    @property
    def clients(self) -> int:
        """Pages connected right now."""
        return len(self._clients)

    def close(self, timeout: float = 10.0) -> None:
        """Stop serving and release the port (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.scene.recorder.remove_listener(self._forward)
        stop = self._stop
        if stop is not None and self._thread.is_alive():
            try:
                self._loop.call_soon_threadsafe(stop.set)
            except RuntimeError:
                pass
        self._thread.join(timeout)

    def serve(self, duration: float | None = None) -> None:
        """Block until Ctrl-C (or ``duration`` [s] has passed), then close.

        SIGTERM stops it like Ctrl-C when called from the main thread. KeyboardInterrupt is
        passed on to the caller after the server has closed.
        """
        deadline = None if duration is None else time.monotonic() + max(float(duration), 0.0)
        try:
            with _stop_on_signals():
                while self._thread.is_alive():
                    wait = 0.25 if deadline is None else min(0.25, deadline - time.monotonic())
                    if wait <= 0:
                        break
                    self._thread.join(wait)
        finally:
            self.close()

    def __enter__(self) -> ReplayServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def replay(
    run: Run | Scene | str | os.PathLike[str],
    *,
    port: int | None = None,
    block: bool = True,
    serve_for: float | None = None,
    open_browser: bool = False,
    stream: IO[str] | None = None,
    **options: Any,
) -> ReplayServer:
    """Serve the replay of ``run`` at ``http://127.0.0.1:PORT/`` and print the URL.

    With ``block`` (the default) it serves until Ctrl-C (or for ``serve_for`` [s]) and returns
    the closed server; otherwise it returns the running :class:`ReplayServer` (close it, or use
    it as a context manager). ``options`` are those of :func:`build_scene`. The server listens on
    127.0.0.1 only and never waits for a browser to connect.
    """
    scene = _scene(run, options)
    server = ReplayServer(scene, port=port)
    out = sys.stdout if stream is None else stream
    name = scene.robot.name
    if not block:
        print(f"boundtrack viewer: {name} replay at {server.url} (until closed)", file=out,
              flush=True)
        if open_browser:
            _open(server.url)
        return server
    stop = "press Ctrl-C to stop" if serve_for is None else f"for {serve_for:g} s"
    try:
        with _stop_on_signals():  # before the URL is out: a signal then always stops it cleanly
            print(f"boundtrack viewer: {name} replay at {server.url} ({stop})", file=out,
                  flush=True)
            if open_browser:
                _open(server.url)
            server.serve(serve_for)
    except KeyboardInterrupt:
        print("boundtrack viewer: stopped", file=out, flush=True)
    finally:
        server.close()
    return server


def _open(url: str) -> None:
    import webbrowser

    webbrowser.open(url, new=2)


def show_run(
    run: Run | str | os.PathLike[str],
    *,
    html: str | os.PathLike[str] | None = None,
    stream: IO[str] | None = None,
    **options: Any,
) -> Path | None:
    """Show a run when a command is done: write ``html`` if given, else serve it until Ctrl-C.

    ``options`` are those of :func:`replay` (port, serve_for, open_browser) and
    :func:`build_scene`. Returns the HTML path when one was written.
    """
    out = sys.stdout if stream is None else stream
    if html is not None:
        scene_opts = {k: v for k, v in options.items() if k not in _SERVE_OPTIONS}
        path = export_html(run, html, **scene_opts)
        print(f"boundtrack viewer: wrote {path} (open it in a browser; it works offline)",
              file=out, flush=True)
        return path
    replay(run, stream=out, **options)
    return None


_SERVE_OPTIONS = {"port", "block", "serve_for", "open_browser"}


# --------------------------------------------------------------------------------------------
# Screenshots with a headless Chromium (Playwright from the test extra)

#: JavaScript run in the page: pause the animation, go to a playback time [s], render.
SEEK_JS = """(t) => new Promise((resolve) => {
  const a = viewer.animator;
  a.pause();
  a.seek(t);
  a.display_progress(Math.max(0, Math.min(a.duration, t)));
  viewer.set_dirty();
  requestAnimationFrame(() => requestAnimationFrame(() => resolve(a.duration)));
})"""
#: JavaScript condition true once the page holds the scene and its animation.
READY_JS = "() => window.viewer && viewer.animator && viewer.animator.actions.length > 0"


def launch_chromium(playwright: Any, executable: str = CHROMIUM) -> Any:
    """A headless Chromium driven by Playwright: Debian's binary, never a download."""
    if not Path(executable).is_file():
        raise ViewerError(
            f"{executable} not found; install Debian's chromium (apt-get install chromium) or pass "
            "the browser's path"
        )
    return playwright.chromium.launch(
        executable_path=executable, headless=True, args=list(CHROMIUM_ARGS)
    )


def screenshot(
    target: Run | Scene | str | os.PathLike[str],
    png: str | os.PathLike[str],
    *,
    at: float | None = None,
    size: tuple[int, int] = (1000, 640),
    executable: str = CHROMIUM,
    browser: Any = None,
    timeout: float = 60.0,
    **options: Any,
) -> Path:
    """Save a PNG of the replay page at playback time ``at`` [s] (default: the middle).

    ``target`` is a run (or its .npz, or a Scene), an exported .html file, or an
    ``http://127.0.0.1`` URL of a live viewer. ``browser`` is a Playwright browser to use (else a
    headless Chromium is started from ``executable`` and closed). Needs Playwright (``pip install
    'boundtrack[test]'``); never downloads a browser. The PNG is written atomically.
    """
    text = str(target) if isinstance(target, (str, os.PathLike)) else ""
    out = Path(png)
    tmp_html: Path | None = None
    if text.startswith(("http://", "https://")):
        url = text
    elif text.lower().endswith((".html", ".htm")):
        url = Path(text).resolve().as_uri()
    else:
        scene = _scene(target, options)  # type: ignore[arg-type]
        tmp_html = out.with_name(f".{out.stem}.replay.html")
        export_html(scene, tmp_html)
        url = tmp_html.resolve().as_uri()
    try:
        if browser is not None:
            _shoot(browser, url, out, at, size, timeout)
            return out
        try:
            from playwright.sync_api import sync_playwright
        except ImportError:
            raise MissingDependencyError("playwright", "test") from None
        with sync_playwright() as p:
            own = launch_chromium(p, executable)
            try:
                _shoot(own, url, out, at, size, timeout)
            finally:
                own.close()
    finally:
        if tmp_html is not None and tmp_html.exists():
            tmp_html.unlink()
    return out


def _shoot(
    browser: Any, url: str, out: Path, at: float | None, size: tuple[int, int], timeout: float
) -> None:
    page = browser.new_page(viewport={"width": int(size[0]), "height": int(size[1])})
    try:
        page.goto(url, timeout=timeout * 1000)
        page.wait_for_function(READY_JS, timeout=timeout * 1000)
        duration = float(page.evaluate("() => viewer.animator.duration"))
        page.evaluate(SEEK_JS, 0.5 * duration if at is None else float(at))
        with atomic_path(out) as tmp:
            page.screenshot(path=str(tmp), type="png")
    finally:
        page.close()
