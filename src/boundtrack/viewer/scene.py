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
from ..model.robot import Robot
from ..sim.run import Run, load_run
from .geometry import GHOST_COLOR, geometry_to_meshcat, materials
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
#: Colours (0xRRGGBB) of the actual and desired end-effector paths.
ACTUAL_PATH_COLOR, DESIRED_PATH_COLOR = 0xD62728, 0x2CA02C
# How far right of the motion's centre the camera looks, per metre of camera distance.
_SIDE_SHIFT = 0.15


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
        }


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
    speed = check_number(speed, "speed", "run s per playback s", lower=0.0, strict=True)
    fps = check_number(fps, "fps", "frames/s", lower=0.0, strict=True)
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
            arm_mat, ghost_mat = materials(obj)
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
