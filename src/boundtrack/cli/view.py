"""``boundtrack view``: replay a saved run in the browser (meshcat), live or as one HTML file."""

from __future__ import annotations

import argparse
from pathlib import Path


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port {value} is outside 0..65535")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text} s: must be >= 0")
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text}: must be > 0")
    return value


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    try:
        width, height = (int(v) for v in parts) if len(parts) == 2 else (0, 0)
    except ValueError:
        width = height = 0
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not WIDTHxHEIGHT in pixels, each 16..8192 (e.g. 1280x720)"
        )
    return width, height


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "view",
        help="replay a run in the browser (meshcat), live or as one HTML file",
        description="Replay RUN.npz as a meshcat animation: the arm at q(t), a translucent ghost "
        "at the desired q_d(t), and the actual and desired end-effector paths. Without --html it "
        "serves the replay at http://127.0.0.1:PORT/ (this machine only) until Ctrl-C; with "
        "--html it writes one self-contained page that opens offline. The page's Animations "
        "panel plays, pauses and scrubs (time) the replay.",
    )
    p.add_argument("run", type=Path, metavar="RUN.npz", help="a run saved by boundtrack")
    p.add_argument(
        "--html", type=Path, metavar="OUT.html", help="write one self-contained HTML file instead"
    )
    p.add_argument(
        "--port",
        type=_port,
        default=None,
        help="port on 127.0.0.1 (default: 7000, or the next free one; 0: any free port)",
    )
    p.add_argument(
        "--speed",
        type=_positive,
        default=1.0,
        help="run seconds per playback second (default: 1, real time)",
    )
    p.add_argument(
        "--fps", type=_positive, default=30.0, help="animation frames per second (default: 30)"
    )
    p.add_argument("--no-ghost", action="store_true", help="do not draw the arm at q_d(t)")
    p.add_argument(
        "--no-paths", action="store_true", help="do not draw the end-effector paths"
    )
    p.add_argument(
        "--ee-frame", metavar="FRAME", help="frame whose path is drawn (default: the arm's tip)"
    )
    p.add_argument(
        "--robot",
        metavar="NAME_OR_URDF",
        help="the robot of the run, when its recorded URDF is not on this machine",
    )
    p.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="folder searched for package:// meshes (repeatable)",
    )
    p.add_argument(
        "--serve-for",
        type=_seconds,
        default=None,
        metavar="SECONDS",
        help="stop serving after this many seconds (default: until Ctrl-C)",
    )
    p.add_argument("--open", action="store_true", help="open the URL in the default browser")
    p.add_argument(
        "--screenshot",
        type=Path,
        metavar="OUT.png",
        help="save a PNG of the replay (headless Chromium via Playwright) instead of serving",
    )
    p.add_argument(
        "--at",
        type=_seconds,
        default=None,
        metavar="SECONDS",
        help="playback time of --screenshot (default: the middle of the replay)",
    )
    p.add_argument(
        "--size",
        type=_size,
        default=(1000, 640),
        metavar="WxH",
        help="width and height of --screenshot in pixels (default: 1000x640)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .. import viewer
    from .._io import check_output, write_or_keep

    if args.html is not None:  # every output path, before the scene is built
        check_output(args.html, "--html", suffix=(".html", ".htm"))
    if args.screenshot is not None:
        check_output(args.screenshot, "--screenshot", suffix=".png")
    options = {
        "robot": args.robot,
        "package_dirs": args.package_dir,
        "speed": args.speed,
        "fps": args.fps,
        "ghost": not args.no_ghost,
        "paths": not args.no_paths,
        "ee_frame": args.ee_frame,
    }
    scene = viewer.build_scene(args.run, **options)
    if args.html is not None:
        path = write_or_keep(args.html, lambda p: viewer.export_html(scene, p), "page")
        print(f"boundtrack view: wrote {path} ({path.stat().st_size / 1e6:.1f} MB; opens offline)")
    if args.screenshot is not None:
        target = args.html if args.html is not None else scene
        png = viewer.screenshot(target, args.screenshot, at=args.at, size=args.size)
        print(f"boundtrack view: wrote {png}")
    if args.html is None and args.screenshot is None:
        viewer.replay(scene, port=args.port, serve_for=args.serve_for, open_browser=args.open)
    return 0
