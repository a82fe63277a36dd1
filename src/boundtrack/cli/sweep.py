"""``boundtrack sweep``: a gain or robustness study from a sweep file, resumable, local or Dask."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InputError
from ..sweep import load_sweep, run_sweep


def run(args: argparse.Namespace) -> int:

    spec = load_sweep(args.file)
    if args.scheduler is not None and args.workers is not None:
        raise InputError(
            "--workers sets local processes; with --scheduler the cluster's "
            "workers run the sweep: give one of the two"
        )
    out = args.out if args.out is not None else default_out(spec.name, args.file)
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
    if len(t) and not t["ok"].any():  # nothing to draw: say why, not only which files
        common = t["message"].value_counts().index[0]
        print(f"warning: every member failed, so no figure was drawn (most often: {common}); "
              f"summary.md lists the failures", file=sys.stderr)
    return 0


def default_out(name: str, file: Path) -> Path:
    """``results/sweeps/<name>``: the folder of a sweep run without ``--out``. A name that is
    not one folder's name (empty, ``..``, with a ``/``) would put the sweep elsewhere, or in
    the folder of every sweep, so it is refused."""
    if not name.strip() or name in (".", "..") or "/" in name or "\\" in name:
        raise InputError(
            f"{file}: [sweep] name {name!r} is not a folder name, and without --out it names "
            f"the output folder results/sweeps/<name>; give a name without '/' (such as "
            f"{Path(file).stem!r}) or --out DIR"
        )
    return Path("results/sweeps") / name
