"""Replay a UR5 run (example-robot-data's meshes) in the browser.

The liu_zhu controller (Eq. (14) with the atan saturation) tracks a ramped sinusoid about a raised
posture from a 0.3 rad initial error on the first three joints, with modest gains that keep every
torque well inside the UR5's limits (150 N.m on the base joints, 28 N.m on the wrist). The run is
saved, written as a self-contained HTML replay and served live at http://127.0.0.1:7000/ until
Ctrl-C: the solid arm is q(t), the translucent green arm q_d(t), the lines the paths of tool0.

    python examples/replay_ur5.py                       # write, then serve until Ctrl-C
    python examples/replay_ur5.py --no-serve --screenshot docs/img/replay_ur5.png

The same replay from the command line: ``boundtrack view results/replay_ur5/liu_zhu.npz``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import boundtrack as bt
from boundtrack import viewer

HOME = np.array([0.0, -1.2, 1.4, -1.8, -1.57, 0.0])  # [rad] a raised posture, tool pointing down


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/replay_ur5"))
    parser.add_argument("--no-serve", action="store_true", help="write files, do not serve")
    parser.add_argument("--port", type=int, default=None, help="port on 127.0.0.1")
    parser.add_argument("--screenshot", type=Path, help="also save a PNG (needs Chromium)")
    args = parser.parse_args()

    robot = bt.load_robot("ur5")
    trajectory = bt.RampedSinusoid(
        offset=HOME,  # [rad] c: where q_d starts
        ramp=[0.6, -0.5, 0.7, 0.4, 0.5, 0.8],  # [rad] A: drift of the centre
        amplitude=[0.5, 0.3, 0.4, 0.5, 0.5, 0.6],  # [rad] B
        omega=[1.2, 1.5, 1.8, 2.0, 1.6, 2.2],  # [rad/s]
        rate=1.0,  # [1/s^3] how fast the motion ramps in
    )
    gains = bt.Gains.for_robot(
        robot,
        kp=[60.0, 60.0, 40.0, 8.0, 8.0, 8.0],  # [N.m]
        kd=[20.0, 20.0, 15.0, 3.0, 3.0, 3.0],  # [N.m]
        ke=2.0,
        kxi=2.0,
        u=500.0,  # [1/s]
    )
    controller = bt.make_controller("liu_zhu", robot, gains)
    q0 = HOME + np.array([0.3, -0.3, 0.3, 0.0, 0.0, 0.0])  # [rad] e(0) on the first three joints
    run = bt.simulate(controller, trajectory, 8.0, q0=q0, rate=200.0)
    peak = np.abs(run.tau).max(axis=0)
    print(f"peak |tau| = {peak.round(1).tolist()} N.m (limits {robot.effort_limit.tolist()} N.m)")

    saved = run.save(args.out / "liu_zhu.npz")
    scene = viewer.build_scene(run)
    page = viewer.export_html(scene, args.out / "replay.html")
    print(f"wrote {saved} and {page} ({page.stat().st_size / 1e6:.1f} MB)")
    if args.screenshot is not None:
        print(f"wrote {viewer.screenshot(page, args.screenshot, at=0.4)}")
    if not args.no_serve:
        viewer.replay(scene, port=args.port)  # prints the URL; Ctrl-C stops it


if __name__ == "__main__":
    main()
