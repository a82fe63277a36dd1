"""Replay a UR5 run (example-robot-data's meshes) in the browser.

Runs the certified UR5 experiment of ``examples/ur5.toml`` (liu_zhu, a 0.3 rad sinusoid on every
joint about the zero posture, 0.1 rad initial error, 1 kHz sampled-data control: what
``boundtrack track examples/ur5.toml`` runs), saves the run, writes a self-contained HTML replay
(~9 MB with the meshes; opens offline) and serves it live at http://127.0.0.1:7000/ until Ctrl-C.
The solid arm is q(t), the translucent green arm q_d(t) (apart from it while the initial error
decays, in the first second), the lines the actual (red) and desired (green) paths of tool0.

    python examples/replay_ur5.py                       # write, then serve until Ctrl-C
    python examples/replay_ur5.py --no-serve --screenshot docs/img/replay_ur5.png

The same from the command line: ``boundtrack track examples/ur5.toml --view``, or
``boundtrack view results/replay_ur5/liu_zhu.npz`` for the saved run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from boundtrack import viewer
from boundtrack.experiment.config import load_experiment

EXPERIMENT = Path(__file__).resolve().with_name("ur5.toml")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/replay_ur5"))
    parser.add_argument("--no-serve", action="store_true", help="write files, do not serve")
    parser.add_argument("--port", type=int, default=None, help="port on 127.0.0.1")
    parser.add_argument("--screenshot", type=Path, help="also save a PNG (needs Chromium)")
    args = parser.parse_args()

    experiment = load_experiment(EXPERIMENT)  # robot, trajectory, certified gains, q(0)
    run = experiment.run()
    robot = experiment.robot
    peak = np.abs(run.tau).max(axis=0)
    print(f"peak |tau| = {peak.round(1).tolist()} N.m (limits {robot.effort_limit.tolist()} N.m)")

    saved = run.save(args.out / "liu_zhu.npz")
    scene = viewer.build_scene(run)  # real time, ghost arm and tool0 paths by default
    page = viewer.export_html(scene, args.out / "replay.html")
    print(f"wrote {saved} and {page} ({page.stat().st_size / 1e6:.1f} MB)")
    if args.screenshot is not None:
        print(f"wrote {viewer.screenshot(page, args.screenshot, at=0.5)}")  # [s]
    if not args.no_serve:
        viewer.replay(scene, port=args.port)  # prints the URL; Ctrl-C stops it


if __name__ == "__main__":
    main()
