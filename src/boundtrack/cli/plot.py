"""``boundtrack plot``: figures of one run, or of several runs of one arm on the same panels."""

from __future__ import annotations

import argparse
from pathlib import Path

from .._io import check_output
from ..plots.names import FIGURES
from ..plots.run import run_figures, save_run_figures
from ..sim.run import Run, load_run


def run(args: argparse.Namespace) -> int:
    paths: list[Path] = list(args.runs)
    runs = [load_run(p) for p in paths]
    out = args.out if args.out is not None else paths[0].parent
    check_figure_outputs(out, paths, args.format, "--out")
    written = plot_runs(runs, paths, out, args.format)
    print(f"wrote {len(written)} figures to {out}/: " + ", ".join(p.name for p in written))
    return 0


def check_figure_outputs(out: Path, paths: list[Path], fmt: str, where: str) -> None:
    """The folder and every file :func:`plot_runs` would write there, checked before any figure
    is drawn (``where``: the option that names them, for the message)."""
    check_output(out, where, kind="folder")
    for name in FIGURES:
        check_output(out / f"{figure_stem(paths)}_{name}.{fmt}", where)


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
