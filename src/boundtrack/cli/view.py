"""``boundtrack view``: replay a saved run in the browser (meshcat), live or as one HTML file."""

from __future__ import annotations

import argparse

from .. import viewer
from .._io import check_output, write_or_keep
from ..errors import InputError

#: --size when --screenshot is given without it [px].
DEFAULT_SIZE = (1000, 640)


def _check_option_pairs(args: argparse.Namespace) -> None:
    """Options of one way of showing the run are refused with another (they would be ignored)."""
    shot_only = [o for o, given in (("--at", args.at is not None),
                                    ("--size", args.size is not None)) if given]
    if shot_only and args.screenshot is None:
        named = ", ".join(shot_only)
        raise InputError(f"{named} go{'es' if len(shot_only) == 1 else ''} with --screenshot "
                         f"OUT.png (when and how large the picture is): add --screenshot or "
                         f"leave out {named}")
    serve_only = [o for o, given in (("--port", args.port is not None),
                                     ("--serve-for", args.serve_for is not None),
                                     ("--open", args.open)) if given]
    writes = [o for o, path in (("--html", args.html), ("--screenshot", args.screenshot))
              if path is not None]
    if serve_only and writes:
        serving, files = ", ".join(serve_only), " and ".join(writes)
        raise InputError(f"{serving} {'is' if len(serve_only) == 1 else 'are'} for serving the "
                         f"replay live, which {files} replace{'s' if len(writes) == 1 else ''} "
                         f"by a file: leave out {serving}, or {files} to serve")


def run(args: argparse.Namespace) -> int:
    _check_option_pairs(args)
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
        png = viewer.screenshot(target, args.screenshot, at=args.at,
                                 size=args.size or DEFAULT_SIZE)
        print(f"boundtrack view: wrote {png}")
    if args.html is None and args.screenshot is None:
        viewer.replay(scene, port=args.port, serve_for=args.serve_for, open_browser=args.open)
    return 0
