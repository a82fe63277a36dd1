"""``boundtrack view``: replay a saved run in the browser (meshcat), live or as one HTML file."""

from __future__ import annotations

import argparse

from .. import viewer
from .._io import check_output, write_or_keep


def run(args: argparse.Namespace) -> int:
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
