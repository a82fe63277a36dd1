"""Replay the paper's 2-DOF study (Liu & Zhu 2009, liu_zhu controller) in the browser.

Simulates the proposed controller on the paper's direct-drive arm for 10 s, saves the run, writes a
self-contained HTML replay (opens offline) and serves it live at http://127.0.0.1:7000/ until
Ctrl-C. The solid arm is the actual q(t), the translucent green arm the desired q_d(t) (visible
while the tracking error is large, in the first second), the lines the actual (red) and desired
(green) paths of the arm's tip.

    python examples/replay_2dof.py                      # write, then serve until Ctrl-C
    python examples/replay_2dof.py --no-serve           # only write the run and the HTML page
    python examples/replay_2dof.py --no-serve --screenshot docs/img/replay_2dof.png

The same replay from the command line: ``boundtrack view results/replay_2dof/liu_zhu.npz``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import boundtrack as bt
from boundtrack import viewer
from boundtrack.analysis import metrics
from boundtrack.paper import study as paper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/replay_2dof"))
    parser.add_argument("--no-serve", action="store_true", help="write files, do not serve")
    parser.add_argument("--port", type=int, default=None, help="port on 127.0.0.1")
    parser.add_argument("--screenshot", type=Path, help="also save a PNG (needs Chromium)")
    args = parser.parse_args()

    robot = bt.load_robot("direct_drive_2dof")
    # the paper's setting: K_p = (4.5, 4) N.m, K_d = (1.5, 0.5) N.m, K_e = K_xi = (3, 2),
    # U = 500 1/s, T = 10 s, q(0) = 0 so e(0) = (5, 10) deg
    run = paper.run_paper("liu_zhu", robot=robot)
    peak = metrics.peak_torque(run)  # [N.m]
    print(f"peak |tau| = {peak.round(2).tolist()} N.m (limits {robot.effort_limit.tolist()} N.m)")

    saved = run.save(args.out / "liu_zhu.npz")
    scene = viewer.build_scene(run)  # real time, ghost arm and tip paths by default
    page = viewer.export_html(scene, args.out / "replay.html")
    print(f"wrote {saved} and {page}")
    if args.screenshot is not None:
        # the moment the ghost is furthest from the arm: the largest tracking error
        at = float(run.t[np.argmax(np.linalg.norm(run.e, axis=1)[: len(run.t) // 2])])
        print(f"wrote {viewer.screenshot(page, args.screenshot, at=max(at, 0.3))}")
    if not args.no_serve:
        viewer.replay(scene, port=args.port)  # prints the URL; Ctrl-C stops it


if __name__ == "__main__":
    main()
