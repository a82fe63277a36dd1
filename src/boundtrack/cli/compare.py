"""``boundtrack compare``: the bounded law beside computed torque, PD+ and saturated PD + G."""

from __future__ import annotations

import argparse
from pathlib import Path

from .experiment_args import add_experiment_arguments, load


def offsets(text: str) -> list[float]:
    """``--offsets`` text: positive numbers separated by commas, ``0.1,0.5,1,2`` [rad]."""
    parts = [x.strip() for x in text.split(",") if x.strip()]
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if not values or not all(0.0 < v < float("inf") for v in values):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a list of positive numbers [rad], e.g. 0.1,0.5,1,2")
    return values


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "compare",
        help="run the bounded law beside computed torque, PD+ and saturated PD + gravity",
        description="Run the experiment's initial error and larger ones (--offsets, clipped to "
        "the joint limits) with the bounded law under certified gains and with each baseline "
        "tuned to the same linearised bandwidth, all clipped at tau_M and sampled at the "
        "experiment's rate; write a table (CSV, Markdown) and a figure of error and torque.",
    )
    add_experiment_arguments(p, "an arm name (boundtrack robots) for its default experiment")
    p.add_argument("--out", type=Path, default=None,
                   help="folder for compare.csv, compare.md, compare.png "
                   "(default: results/compare/<experiment>)")
    p.add_argument("--offsets", type=offsets, default=None, metavar="D1,D2,...",
                   help="initial offsets from q_d(0) [rad, m on prismatic joints], clipped to "
                   "the joint limits (default: 0.1,0.5,1,2)")
    p.add_argument("--duration", type=float, default=None, help="override the duration [s]")
    p.add_argument("--rate", type=float, default=None, help="override the control rate [Hz]")
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..analysis.compare import (
        BASELINES,
        DEFAULT_OFFSETS,
        check_reference,
        compare,
        write_comparison,
    )

    ex = load(args)
    check_reference(ex)
    sweep = args.offsets or list(DEFAULT_OFFSETS)
    print(f"{ex.robot.name}: {ex.duration:g} s sampled at {ex.rate:g} Hz, the experiment's "
          f"initial error and offsets {', '.join(f'{d:g}' for d in sweep)}")
    bar = tqdm(total=(len(BASELINES) + 1) * (len(sweep) + 1), unit="run",
               disable=args.no_progress, leave=False)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    try:
        result = compare(ex, sweep, progress=progress)
    finally:
        bar.close()
    print(result.markdown())
    out = args.out or Path("results/compare") / ex.name
    files = write_comparison(result, out)
    print(f"written to {out}/: " + ", ".join(f.name for f in files))
    return 0
