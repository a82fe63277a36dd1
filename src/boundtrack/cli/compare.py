"""``boundtrack compare``: the bounded law beside computed torque, PD+ and saturated PD + G."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .._io import check_output, write_or_keep
from .._progress import progress_bar
from ..experiment.compare import (
    BASELINES,
    DEFAULT_OFFSETS,
    check_reference,
    compare,
    write_comparison,
)
from .experiment_args import load

#: The files compare writes in its --out folder.
OUTPUT_FILES = ("compare.csv", "compare.md", "compare.png")


def run(args: argparse.Namespace) -> int:
    ex = load(args)
    check_reference(ex)
    out = args.out or Path("results/compare") / ex.name
    check_output(out, "--out", kind="folder")  # every output path, before the runs
    for name in OUTPUT_FILES:
        check_output(out / name, "--out")
    sweep = args.offsets or list(DEFAULT_OFFSETS)
    print(f"{ex.robot.name}: {ex.duration:g} s sampled at {ex.rate:g} Hz, the experiment's "
          f"initial error and offsets {', '.join(f'{d:g}' for d in sweep)}")
    bar = progress_bar((len(BASELINES) + 1) * (len(sweep) + 1), "runs", desc=ex.name,
                       disable=args.no_progress, leave=False)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    try:
        result = compare(ex, sweep, progress=progress,
                         note=lambda text: print(f"{ex.name}: {text}", file=sys.stderr,
                                                 flush=True))
    finally:
        bar.close()
    print(result.markdown())
    files: list[Path] = []
    write_or_keep(out, lambda folder: files.extend(write_comparison(result, folder)),
                  "comparison", kind="folder")
    print(f"written to {out}/: " + ", ".join(f.name for f in files))
    return 0
