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

Geometry comes from the robot's Pinocchio visual model (``load_visuals=True``): meshes from the
files Pinocchio resolved (``package://`` paths), read through trimesh with their own colours and
the mesh scale applied; boxes, cylinders, spheres, capsules and cones as meshcat primitives in
the colours of the URDF's materials (read with yourdfpy). The camera frames the arm's bounding
box over the run and the grid lies under the base. Times: playback time = (t - t_0) / speed
[s], so the default speed 1 is real time.

One module per step, in the order data flows:

- :mod:`.run_robot`: the run's robot, with its visual geometry (:func:`robot_for_run`);
- :mod:`.geometry`: Pinocchio geometry -> meshcat shapes and materials;
- :mod:`.recorder`: the meshcat window that keeps the scene (:class:`SceneRecorder`);
- :mod:`.scene`: the animated scene of a run (:func:`build_scene`, :func:`export_html`);
- :mod:`.page`: the HTML page around a scene, exported or live;
- :mod:`.server`: the 127.0.0.1-only server (:func:`replay`, :func:`show_run`);
- :mod:`.browser`: PNG screenshots through a headless Chromium (:func:`screenshot`).
"""

from __future__ import annotations

import warnings

# meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop. Imported quietly here, before the
# submodules import it: importing any of them runs this file first.
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as mg

from ..errors import ViewerError
from .browser import (
    CHROMIUM,
    CHROMIUM_ARGS,
    READY_JS,
    SEEK_JS,
    launch_chromium,
    screenshot,
)
from .geometry import GHOST_COLOR, GHOST_OPACITY, geometry_to_meshcat, urdf_colors
from .recorder import SceneRecorder
from .run_robot import end_effector_frame, robot_for_run
from .scene import (
    ACTUAL_PATH_COLOR,
    DEFAULT_FPS,
    DESIRED_PATH_COLOR,
    MAX_FRAMES,
    MAX_PATH_POINTS,
    ROOT,
    Scene,
    build_scene,
    export_html,
)
from .server import DEFAULT_PORT, HOST, PORT_ATTEMPTS, ReplayServer, replay, show_run

__all__ = [
    "ACTUAL_PATH_COLOR",
    "CHROMIUM",
    "CHROMIUM_ARGS",
    "DEFAULT_FPS",
    "DEFAULT_PORT",
    "DESIRED_PATH_COLOR",
    "GHOST_COLOR",
    "GHOST_OPACITY",
    "HOST",
    "MAX_FRAMES",
    "MAX_PATH_POINTS",
    "PORT_ATTEMPTS",
    "READY_JS",
    "ROOT",
    "SEEK_JS",
    "ReplayServer",
    "Scene",
    "SceneRecorder",
    "ViewerError",
    "build_scene",
    "end_effector_frame",
    "export_html",
    "geometry_to_meshcat",
    "launch_chromium",
    "meshcat",
    "mg",
    "replay",
    "robot_for_run",
    "screenshot",
    "show_run",
    "urdf_colors",
]
