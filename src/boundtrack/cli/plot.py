"""``boundtrack plot``: figures of one run, or of several runs of one arm on the same panels."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..plots.run import FIGURES, FORMATS, run_figures, save_run_figures
from ..sim.run import Run, load_run


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "plot",
        help="draw a run's error, tracking, torque and filter figures (several runs compared)",
        description="Draw the figures of saved runs (.npz from track, reproduce or "
        "boundtrack.Run.save): the tracking error with its settling band, q against q_d, the "
        "torque against +-tau_M and the certified bound, and the filter output xi against the "
        "velocity error, one file per figure, in each joint's units (rad or m, N.m or N). "
        "Several runs of one arm are drawn on the same panels. Files: <stem>_<figure>.<format> "
        f"for the figures {', '.join(FIGURES)}.",
        epilog="examples:\n"
        "  boundtrack plot results/track/ur5.npz\n"
        "  boundtrack plot results/paper_2dof/runs/*.npz --out figures --format svg\n"
        "exit status: 0 figures written; 2 a file that is not a run, or runs of different arms",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN.npz", help="saved run file(s)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder of the figures (default: the first run's folder)")
    p.add_argument("--format", choices=FORMATS, default="png",
                   help="file format of the figures (default: png)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    paths: list[Path] = list(args.runs)
    runs = [load_run(p) for p in paths]
    out = args.out if args.out is not None else paths[0].parent
    written = plot_runs(runs, paths, out, args.format)
    print(f"wrote {len(written)} figures to {out}/: " + ", ".join(p.name for p in written))
    return 0


def plot_runs(runs: list[Run], paths: list[Path], out: Path, fmt: str = "png") -> list[Path]:
    """Draw and write the figures of ``runs`` (loaded from ``paths``) into ``out``."""
    labels = run_labels(paths)
    figures = run_figures(runs, labels)
    return save_run_figures(figures, out, figure_stem(paths), fmt)


def run_labels(paths: list[Path]) -> list[str]:
    """Each run's name in the legend: its file's stem, with its folder when stems repeat."""
    stems = [p.stem for p in paths]
    if len(set(stems)) == len(stems):
        return stems
    named = [f"{p.parent.name}/{p.stem}" for p in paths]
    return named if len(set(named)) == len(named) else [str(p) for p in paths]


def figure_stem(paths: list[Path]) -> str:
    """The figures' file-name prefix: the run's stem, or the compared runs' stems joined."""
    stems = list(dict.fromkeys(p.stem for p in paths))
    if len(stems) == 1:
        return stems[0] if len(paths) == 1 else f"{stems[0]}_x{len(paths)}"
    if len(stems) <= 3:
        return "_vs_".join(stems)
    return f"{stems[0]}_and_{len(stems) - 1}_more"
