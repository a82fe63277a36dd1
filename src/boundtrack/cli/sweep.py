"""``boundtrack sweep``: a gain or robustness study from a sweep file, resumable, local or Dask."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "sweep",
        help="run a gain / robustness sweep (grid or random members), resumable",
        description="Simulate and score every member of SWEEP.toml (gains, initial errors, model "
        "errors, payload, encoder effects, control rate) and write DIR/results.parquet, "
        "DIR/summary.md and plots. An interrupted sweep resumes where it stopped when run "
        "again with the same --out. Needs: pip install 'boundtrack[sweep]'.",
    )
    p.add_argument("file", type=Path, metavar="SWEEP.toml", help="the sweep file")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output folder (default: results/sweeps/<sweep name>)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the batches on the Dask cluster whose scheduler listens at ADDRESS "
        "(e.g. tcp://127.0.0.1:8786) instead of local worker processes",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes (default: the number of CPUs; 0: run in this process)",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="run a very large sweep (over a million members, or over an hour estimated on "
        "this machine) without asking for this confirmation",
    )
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..sweep import load_sweep, run_sweep

    spec = load_sweep(args.file)
    if args.scheduler is not None and args.workers is not None:
        raise InputError(
            "--workers sets local processes; with --scheduler the cluster's "
            "workers run the sweep: give one of the two"
        )
    out = args.out if args.out is not None else Path("results/sweeps") / spec.name
    result = run_sweep(
        spec, out, scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress,
        yes=args.yes,
    )
    t = result.table
    print(
        f"{spec.name}: {len(t)} members ({result.computed} computed now, {result.reused} "
        f"already done), {int((~t['ok']).sum())} failed, {int(t['certified'].sum())} certified, "
        f"{int(t['limit_hit'].sum())} reached a torque limit; {result.wall_time:.1f} s"
    )
    print(
        f"wrote {len(result.files)} files to {out}/: "
        + ", ".join(str(f.relative_to(out)) for f in result.files)
    )
    return 0
