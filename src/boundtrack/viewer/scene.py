"""A run as an animated meshcat scene: the arm at q(t), the ghost at q_d(t), the end-effector
paths, framed by the camera; playback time = (t - t_0) / speed [s]. Also its export as one
self-contained HTML page."""

from __future__ import annotations

import html as _html
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation

from .._checks import check_number
from .._io import write_text_atomic
from ..errors import InputError, ModelError
from ..model.robot import Robot, frame_id
from ..sim.run import Run, load_run
from .geometry import GHOST_COLOR, geometry_to_meshcat, materials, shape_points, urdf_colors
from .page import render_page
from .recorder import SceneRecorder
from .run_robot import end_effector_frame, robot_for_run

#: Scene node (under meshcat's ``/meshcat``) holding everything a replay draws.
ROOT = "boundtrack"
#: Playback frames per second [1/s] of the animation, by default.
DEFAULT_FPS = 30.0
#: Most animation frames one replay holds (lower ``fps`` or raise ``speed`` beyond it).
MAX_FRAMES = 20_000
#: Most points drawn per end-effector path.
MAX_PATH_POINTS = 4_000
#: Most of the run's samples (besides every animation frame) the arm's bounding box is taken over.
BOX_SAMPLES = 1_000
#: Spread [m] below which the default end-effector frame's path counts as one point.
STILL = 1e-6
#: Colours (0xRRGGBB) of the actual and desired end-effector paths.
ACTUAL_PATH_COLOR, DESIRED_PATH_COLOR = 0xD62728, 0x2CA02C
# Framing: meshcat's vertical field of view [deg], the page's width / height assumed, the share of
# the width its controls cover on the right, and the share of the half-view the arm may fill.
_FOV, _ASPECT, _PANEL, _FIT = 75.0, 1.6, 0.25, 0.92
# The floor grid: cell sizes tried [m] (the smallest giving at most 24 cells a side) and colour.
_GRID_CELLS, _GRID_COLOR = (0.05, 0.1, 0.25, 0.5, 1.0), 0x5A6270


@dataclass
class Scene:
    """A run as a meshcat scene: the visualizer holding it and what it shows.

    ``duration`` [s] is the playback length ((t_end - t_0) / speed), ``fps`` [1/s] the playback
    frame rate of the animation, ``frames`` its number of key frames. ``vis`` is a
    :class:`meshcat.Visualizer`: objects drawn through it join the scene (and reach open pages
    while a :class:`ReplayServer` serves it). ``box`` [m] is the arm's bounding box over the run
    (rows: the lowest and highest x, y, z of every visual and path), ``center`` [m] its centre,
    ``target`` [m] the world point the camera looks at (inside the box), ``camera`` [m] the
    camera's position relative to ``target``, ``floor`` [m] the height of the grid: the base's
    lowest point.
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
    box: np.ndarray
    floor: float

    def messages(self) -> list[bytes]:
        return self.recorder.messages()

    def html(self) -> str:
        """One self-contained HTML page holding the viewer script and the scene."""
        return render_page(self.messages(), self.title, self.legend, live=False, meta=self.info())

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
            "messages": len(self.messages()),
            "box": self.box.tolist(),
            "floor": self.floor,
        }


def _playback_times(run: Run, speed: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(key frame numbers, run times [s]) of the animation: frame k plays at k / fps seconds."""
    play = run.duration / speed
    count = play * fps
    # too many frames (speed 1e-300 asks for 1e300) are refused below, never allocated
    n = int(np.floor(count + 1e-9)) if count <= MAX_FRAMES else MAX_FRAMES
    frames = np.arange(n + 1, dtype=float)
    if count - n > 1e-6:
        frames = np.append(frames, count)  # the last sample, between two frames
    if frames.size > MAX_FRAMES:
        raise InputError(
            f"the replay would hold {max(count + 1, frames.size):.6g} animation frames "
            f"({run.duration:g} s at speed {speed:g}, {fps:g} frames/s); the limit is "
            f"{MAX_FRAMES}: lower fps or raise speed"
        )
    return frames, run.t[0] + speed * frames / fps


def _interpolate(t: np.ndarray, tq: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(tq, t, values[:, j]) for j in range(values.shape[1])])


def _caption(run: Run, robot: Robot, speed: float, ghost: bool, paths: bool,
             tip: str = "") -> str:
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
            f"end-effector paths{tip}"
        )
    lines = [" &middot; ".join(parts[:1]), " &middot; ".join(parts[1:])]
    lines.append("Controls: Animations &rsaquo; default &rsaquo; play, pause, reset, time (scrub)")
    if not run.success:
        lines.append(f"<b>run stopped early</b>: {_html.escape(run.message)}")
    return "<br>".join(lines)


@dataclass
class _Drawn:
    """One visual as drawn: its node name, Pinocchio object, meshcat shape, the shape's fixed
    placement in the object's frame, its materials, and points bounding it (see
    :func:`shape_points`)."""

    name: str
    obj: pin.GeometryObject
    shape: Any
    intrinsic: np.ndarray
    arm: mg.Material
    ghost: mg.Material
    points: np.ndarray
    radius: float


def _drawn_shapes(robot: Robot) -> list[_Drawn]:
    """Every visual of the robot that meshcat can draw, with the URDF's colours (warns about the
    others, refuses a robot with none)."""
    vmodel = robot.visual_model
    assert vmodel is not None  # robot_for_run loads visuals
    colors = urdf_colors(robot.source) if Path(robot.source).is_file() else {}
    shapes: list[_Drawn] = []
    skipped: list[str] = []
    for obj in vmodel.geometryObjects:
        rgba = colors.get(obj.name)
        converted = geometry_to_meshcat(obj, rgba)
        if converted is None:
            skipped.append(f"{obj.name} ({type(obj.geometry).__name__})")
            continue
        shape, intrinsic = converted
        arm, ghost = materials(obj, shape, rgba)
        points, radius = shape_points(shape, intrinsic)
        shapes.append(_Drawn(obj.name.replace("/", "_"), obj, shape, intrinsic, arm, ghost,
                             points, radius))
    if skipped:
        warnings.warn(
            f"robot {robot.name!r}: visual geometry not drawn: {', '.join(skipped)}", stacklevel=3
        )
    if not shapes:
        raise ModelError(
            f"robot {robot.name!r} has no visual geometry to draw (its URDF's <visual> elements); "
            "add <visual> geometry to the links"
        )
    return shapes


class _Kinematics:
    """Placements of the drawn visuals and of one frame at joint angles, by Pinocchio's forward
    kinematics."""

    def __init__(self, robot: Robot, shapes: list[_Drawn], frame: int) -> None:
        self.robot, self.frame = robot, frame
        self.offset = np.zeros(3)  # [m] the point of the frame whose path is drawn
        self.model, self.vmodel = robot.model, robot.visual_model
        self.data, self.gdata = self.model.createData(), pin.GeometryData(self.vmodel)
        self.ids = [self.vmodel.getGeometryId(d.obj.name) for d in shapes]

    def placements(self, theta: np.ndarray) -> np.ndarray:
        """(samples, visuals, 4, 4) world placements of the visuals at rows of joint angles."""
        out = np.empty((theta.shape[0], len(self.ids), 4, 4))
        for k, th in enumerate(theta):
            pin.forwardKinematics(self.model, self.data, self.robot.configuration(th))
            pin.updateGeometryPlacements(self.model, self.data, self.vmodel, self.gdata)
            for j, i in enumerate(self.ids):
                out[k, j] = self.gdata.oMg[i].homogeneous
        return out

    def path(self, theta: np.ndarray) -> np.ndarray:
        """(samples, 3) world positions [m] of the frame at rows of joint angles."""
        out = np.empty((theta.shape[0], 3))
        for k, th in enumerate(theta):
            pin.framesForwardKinematics(self.model, self.data, self.robot.configuration(th))
            out[k] = self.data.oMf[self.frame].act(self.offset)
        return out

    def far_point(self, shapes: list[_Drawn]) -> np.ndarray | None:
        """The point [m] of the visuals on the frame's joint farthest from the frame's origin,
        in the frame; None when the joint carries no visual."""
        f = self.model.frames[self.frame]
        pts = [(f.placement.inverse() * d.obj.placement).homogeneous
               @ np.vstack([d.points.T, np.ones(len(d.points))]) for d in shapes
               if d.obj.parentJoint == f.parentJoint and d.points.size]
        if not pts:
            return None
        local = np.hstack(pts)[:3].T
        return local[int(np.argmax(np.linalg.norm(local, axis=1)))]


def _extent(shapes: list[_Drawn], poses: np.ndarray, chunk: int = 256) -> np.ndarray:
    """[[x, y, z]_min, [x, y, z]_max] [m] of the visuals at every placement of ``poses``.

    Exact for the points of each shape: per placement the extremes of R p + t over the points,
    as one matrix product per block of ``chunk`` placements."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for j, d in enumerate(shapes):
        if not d.points.size:
            continue
        for start in range(0, poses.shape[0], chunk):
            block = poses[start : start + chunk, j]
            rotated = (block[:, :3, :3].reshape(-1, 3) @ d.points.T).reshape(-1, 3, len(d.points))
            t = block[:, :3, 3]
            lo = np.minimum(lo, (rotated.min(axis=2) + t).min(axis=0) - d.radius)
            hi = np.maximum(hi, (rotated.max(axis=2) + t).max(axis=0) + d.radius)
    return np.array([lo, hi])


def _floor(shapes: list[_Drawn], poses: np.ndarray) -> float:
    """Height [m] of the base's lowest point: the visuals fixed to the world (Pinocchio's joint
    0); 0 (the root link's origin) when the base has none."""
    fixed = [j for j, d in enumerate(shapes) if d.obj.parentJoint == 0 and d.points.size]
    if not fixed:
        return 0.0
    return float(min(_extent([shapes[j]], poses[:1, [j]])[0, 2] for j in fixed))


def _replayable(run: Run | str | os.PathLike[str]) -> Run:
    """The run (loaded from a path), refused when it has fewer than two samples or non-finite
    joint angles."""
    if not isinstance(run, Run):
        run = load_run(run)
    if run.t.size < 2 or not run.duration > 0:
        raise InputError("the run has fewer than two samples in time; there is nothing to replay")
    bad = ~np.all(np.isfinite(run.q), axis=1)
    if bad.any():
        raise InputError(
            f"the run's joint angles q are not finite from t = {run.t[np.argmax(bad)]:g} s on; "
            "it cannot be replayed"
        )
    return run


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
    :func:`end_effector_frame`). The camera looks at the arm's bounding box over the run (every
    visual, meshes' extents included, at every animation frame and at up to :data:`BOX_SAMPLES`
    of the run's samples) and the grid lies at the height of the base's lowest point.
    ``camera`` is the camera position [m] relative to the point it looks at (default: along the
    normal of the motion's plane for a planar arm, else from the front right, a little above, as
    near as shows the whole box).
    """
    run = _replayable(run)
    speed = check_number(speed, "speed", "run s per playback s", lower=0.0, strict=True)
    fps = check_number(fps, "fps", "frames/s", lower=0.0, strict=True)
    has_desired = bool(np.all(np.isfinite(run.q_des)))
    ghost = bool(ghost and has_desired)
    robot = robot_for_run(run, robot, package_dirs)
    model = robot.model
    default_frame = ee_frame is None
    if ee_frame is None:
        ee_frame = end_effector_frame(robot)
    ee_id = frame_id(model, ee_frame)
    if ee_id is None:
        names = ", ".join(f.name for f in model.frames)
        raise InputError(f"robot {robot.name!r} has no frame {ee_frame!r}; frames: {names}")
    shapes = _drawn_shapes(robot)
    kin = _Kinematics(robot, shapes, ee_id)
    frames, t_frames = _playback_times(run, speed, fps)

    arms = {"actual": run.q} | ({"desired": run.q_des} if ghost else {})
    poses = {key: kin.placements(_interpolate(run.t, t_frames, q)) for key, q in arms.items()}
    idx = np.unique(np.linspace(0, run.t.size - 1, min(run.t.size, MAX_PATH_POINTS)).astype(int))
    ee, tip = _end_effector_paths(kin, shapes, run, idx, ee_frame, default_frame,
                                  bool(paths and has_desired))
    paths = bool(paths)
    box, floor, target, cam = _framing(shapes, kin, arms, poses, ee, idx, camera)

    recorder = SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    _set_view(vis, target, cam, box, floor)
    _draw(vis[ROOT], shapes, poses, ee if paths else {})
    _animate(vis, shapes, poses, frames, fps, autoplay)

    return Scene(
        vis=vis,
        recorder=recorder,
        robot=robot,
        title=f"boundtrack replay: {robot.name}",
        legend=_caption(run, robot, speed, ghost, paths, tip),
        duration=run.duration / speed,
        speed=speed,
        fps=fps,
        frames=int(frames.size),
        ee_frame=ee_frame,
        geometry=[d.name for d in shapes],
        ghost=ghost,
        paths=paths,
        center=box.mean(axis=0),
        target=target,
        camera=cam,
        box=box,
        floor=floor,
    )


def _end_effector_paths(kin: _Kinematics, shapes: list[_Drawn], run: Run, idx: np.ndarray,
                        ee_frame: str, default_frame: bool, desired: bool
                        ) -> tuple[dict[str, np.ndarray], str]:
    """The actual (and, when ``desired``, the desired) path of ``ee_frame`` at the samples
    ``idx``, and the caption's note on which point of it they trace. A default frame whose
    origin stays put (on its joint's axis: a link's origin) traces the far end of the visuals
    on that joint instead."""
    ee = {"actual": kin.path(run.q[idx])}
    tip = ""
    if default_frame and np.ptp(ee["actual"], axis=0).max() < STILL:
        far = kin.far_point(shapes)
        if far is not None:
            kin.offset = far
            ee["actual"], tip = kin.path(run.q[idx]), _html.escape(
                f" (of the far end of {ee_frame!r}, whose origin stays on its joint's axis)")
    if desired:
        ee["desired"] = kin.path(run.q_des[idx])
    return ee, tip


def _framing(shapes: list[_Drawn], kin: _Kinematics, arms: dict[str, np.ndarray],
             poses: dict[str, np.ndarray], ee: dict[str, np.ndarray], idx: np.ndarray,
             camera: Sequence[float] | None) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """(bounding box [m] of every visual and path over the run, the floor's height [m], the
    camera's target and position [m]): the box from the animation frames and up to
    :data:`BOX_SAMPLES` of the path samples ``idx``; the view's direction from the motion's
    shape (visual origins and the tool's path)."""
    few = idx[np.unique(np.linspace(0, idx.size - 1, min(idx.size, BOX_SAMPLES)).astype(int))]
    sampled = np.concatenate([kin.placements(q[few]) for q in arms.values()] + list(poses.values()))
    box = _extent(shapes, sampled)
    box = np.array([np.minimum(box[0], np.min([p.min(axis=0) for p in ee.values()], axis=0)),
                    np.maximum(box[1], np.max([p.max(axis=0) for p in ee.values()], axis=0))])
    floor = _floor(shapes, sampled)
    origins = np.vstack([sampled[:, :, :3, 3].reshape(-1, 3)] + list(ee.values()))
    points = np.vstack([_world_points(shapes, pose) for pose in poses.values()] + list(ee.values()))
    target, cam = _frame_camera(box, points, origins, camera)
    return box, floor, target, cam


def _set_view(
    vis: meshcat.Visualizer, target: np.ndarray, cam: np.ndarray, box: np.ndarray, floor: float
) -> None:
    """Camera, grid and axes first (a page then frames the arm from its first message on).

    The camera looks at the origin (meshcat 0.3.2 cannot move its target): the scene is moved
    so that ``target`` sits there; the axes move along. meshcat's 20 m grid gives way to one
    sized to the arm's box (:func:`_grid_lines`), at the height of the base's lowest point.
    """
    # The camera sits under a node turned +90 deg about x: its local (x, y, z) is world (x, z, -y).
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(cam[0]), float(cam[2]), float(-cam[1])]
    )
    shift = np.eye(4)
    shift[:3, 3] = -target
    lines, middle = _grid_lines(box)
    grid = shift.copy()
    grid[:3, 3] += [middle[0], middle[1], floor]
    vis["/Grid"].set_object(lines)
    vis["/Grid"].set_transform(grid)
    vis["/Axes"].set_transform(shift)
    vis.set_transform(shift)


def _grid_lines(box: np.ndarray) -> tuple[mg.LineSegments, np.ndarray]:
    """A grid in its x-y plane covering the box's footprint with a margin, and its centre (x, y)
    [m]: square cells of 5 cm to 1 m, at most 24 along the longer side.

    Short lines that stay in front of the camera: meshcat's own 20 m grid runs behind it, and
    software WebGL (SwiftShader, headless) then drops the near half of its lines.
    """
    lo, hi = box[0, :2], box[1, :2]
    middle = 0.5 * (lo + hi)
    reach = 0.5 * (hi - lo) * 1.25 + 0.05  # half the sides [m]
    step = next((c for c in _GRID_CELLS if 2 * reach.max() / c <= 24), _GRID_CELLS[-1])
    nx, ny = (int(np.ceil(r / step)) for r in reach)
    ex, ey = step * nx, step * ny
    segments = [((x, -ey), (x, ey)) for x in step * np.arange(-nx, nx + 1)]
    segments += [((-ex, y), (ex, y)) for y in step * np.arange(-ny, ny + 1)]
    pts = np.array([[a[0], a[1], 0.0] for seg in segments for a in seg], dtype=np.float32)
    material = mg.LineBasicMaterial(color=_GRID_COLOR, transparent=True, opacity=0.7)
    return mg.LineSegments(mg.PointsGeometry(pts.T), material), middle


def _draw(root: meshcat.Visualizer, shapes: list[_Drawn], poses: dict[str, np.ndarray],
          ee: dict[str, np.ndarray]) -> None:
    """The arms at their first pose and the tool's paths."""
    for key, pose in poses.items():
        for k, d in enumerate(shapes):
            node = root[key][d.name]
            node["shape"].set_object(d.shape, d.arm if key == "actual" else d.ghost)
            node["shape"].set_transform(d.intrinsic)
            node.set_transform(pose[0, k])
    for key, pts in ee.items():
        color = ACTUAL_PATH_COLOR if key == "actual" else DESIRED_PATH_COLOR
        line = mg.PointsGeometry(pts.T.astype(np.float32))
        root["ee_paths"][key].set_object(mg.Line(line, mg.LineBasicMaterial(color=color)))


def _animate(vis: meshcat.Visualizer, shapes: list[_Drawn], poses: dict[str, np.ndarray],
             frames: np.ndarray, fps: float, autoplay: bool) -> None:
    anim = Animation(default_framerate=fps)
    for f_idx, frame_no in enumerate(frames):
        number = int(frame_no) if float(frame_no).is_integer() else float(frame_no)
        with anim.at_frame(vis, number) as frame:
            for key, pose in poses.items():
                for k, d in enumerate(shapes):
                    frame[ROOT][key][d.name].set_transform(pose[f_idx, k])
    vis.set_animation(anim, play=autoplay, repetitions=1)


def _world_points(shapes: list[_Drawn], poses: np.ndarray, most: int = 150) -> np.ndarray:
    """World points [m] of every visual at up to ``most`` of the placements ``poses`` (those of
    spheres grown by their radius along the axes)."""
    pick = np.unique(np.linspace(0, poses.shape[0] - 1, min(poses.shape[0], most)).astype(int))
    out = []
    for j, d in enumerate(shapes):
        pts = d.points
        if d.radius > 0:
            pts = (pts[:, None, :] + d.radius * np.vstack([np.eye(3), -np.eye(3)])).reshape(-1, 3)
        R, t = poses[pick, j, :3, :3], poses[pick, j, :3, 3]
        out.append((np.einsum("sij,kj->ski", R, pts) + t[:, None, :]).reshape(-1, 3))
    return np.vstack(out)


def _frame_camera(
    box: np.ndarray, points: np.ndarray, origins: np.ndarray, camera: Sequence[float] | None
) -> tuple[np.ndarray, np.ndarray]:
    """(point looked at [m], camera position relative to it [m]) for the arm's bounding ``box``.

    The point is the box's centre moved right (so the arm sits left of the controls on the
    page's right), kept inside the box; the default camera is as near as lets every one of
    ``points`` (the arm's, over the run) fit in meshcat's 75 deg field of view on a landscape
    page. ``origins`` (visual origins and tool path) give the default direction of view.
    """
    center = box.mean(axis=0)
    if camera is not None:
        cam = np.asarray(camera, dtype=float).reshape(3)
        if not np.all(np.isfinite(cam)) or np.linalg.norm(cam) == 0:
            raise InputError(f"camera must be a finite, non-zero position [m], got {camera!r}")
        direction = cam / np.linalg.norm(cam)
    else:
        direction = _view_direction(origins - center)
    right = _right_of(direction)
    up = np.cross(right, -direction)
    half = 0.5 * (box[1] - box[0])
    most = np.min([h / abs(r) for h, r in zip(half, right) if abs(r) > 1e-12], initial=np.inf)
    tan_v = _FIT * np.tan(np.radians(0.5 * _FOV))
    tan_h = tan_v * _ASPECT
    left_room, right_room = 1.0, 1.0 - 2.0 * _PANEL  # of the half-width, in NDC
    shift, distance = 0.0, 0.0
    for _ in range(8):  # the shift depends on the distance and back: a few rounds settle it
        p = points - (center + shift * right)
        x, y = p @ right, p @ up
        need = np.maximum(
            np.abs(y) / tan_v, np.where(x < 0, -x / (left_room * tan_h), x / (right_room * tan_h))
        )
        distance = float(np.max(p @ direction + need))
        shift = min(_PANEL * distance * tan_h, float(most))
    target = center + shift * right
    if camera is not None:
        return target, cam
    return target, direction * max(distance, 0.2)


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


def as_scene(run: Run | Scene | str | os.PathLike[str], options: dict[str, Any]) -> Scene:
    """``run`` itself if it is a Scene (then ``options`` must be empty), else its built scene."""
    if isinstance(run, Scene):
        if options:
            raise InputError(
                f"scene options ({', '.join(sorted(options))}) apply when building a scene from "
                "a run; pass the run instead of the Scene"
            )
        return run
    return build_scene(run, **options)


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
    scene = as_scene(run, options)
    return write_text_atomic(target, scene.html())
