"""``boundtrack reproduce``: the paper's 2-DOF study, Table 2 and Figs. 1-5."""

from __future__ import annotations

import argparse
from pathlib import Path

from .._checks import check_number
from .._io import atomic_path, check_output, write_or_keep
from .._progress import progress_bar
from ..paper import background
from ..paper import study as paper
from ..paper.figures import FIGURE_RUNS, render_figures, study_runs
from ..paper.table2 import side_by_side, write_tables

#: What ``reproduce`` writes in its folder, besides ``runs/<controller>.npz``.
OUTPUT_FILES = ("table2.csv", "table2.md", *(f"fig{i}.png" for i in range(1, 6)))


def _simulate(duration: float, quiet: bool, drawing: background.FigureProcess | None
              ) -> paper.Study:
    """The study's runs, with a progress bar; each sent to ``drawing`` as it ends."""
    n_runs = len(paper.CONTROLLERS) + sum(eg != paper.ERROR_GAINS for eg in paper.FIG2_ERROR_GAINS)
    bar = progress_bar(
        round(n_runs * duration, 3),
        "simulated s",
        disable=quiet,
        mininterval=0.25,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} simulated s [{elapsed}<{remaining}]",
    )
    state: dict[str, object] = {"label": None, "offset": -duration}

    def progress(label: str, t: float) -> None:
        if label != state["label"]:  # the next run starts
            state["label"] = label
            state["offset"] = float(state["offset"]) + duration  # type: ignore[arg-type]
            bar.set_description(label, refresh=False)
        # absolute position, clamped: summed increments could pass the total by rounding
        bar.n = min(bar.total, float(state["offset"]) + t)  # type: ignore[arg-type]
        bar.update(0)

    try:
        return paper.run_study(duration=duration, progress=progress,
                               done=None if drawing is None else drawing.send)
    finally:
        bar.close()


def _write_bytes(path: Path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path


def run(args: argparse.Namespace) -> int:
    duration = paper.DURATION if args.duration is None else float(args.duration)
    check_number(duration, "--duration", "s", lower=0.0, strict=True)
    out: Path = args.out
    check_output(out, "--out", kind="folder")  # every output path, before the work
    for name in OUTPUT_FILES:
        check_output(out / name, "--out")
    check_output(out / "runs", "--out", kind="folder")
    drawing = background.start()  # before the simulator's import and the progress bar's thread
    try:
        study = _simulate(duration, args.no_progress, drawing)
        rows = study.rows()
        written: list[Path] = []
        pngs: dict[str, bytes] = {}

        def write_all(folder: Path) -> None:
            tables = write_tables(rows, folder, duration)
            runs = [r.save(folder / "runs" / f"{name}.npz") for name, r in study.runs.items()]
            if not pngs:  # drawn meanwhile in the other process, or now
                pngs.update(drawing.pngs() if drawing is not None
                            else render_figures(study_runs(study).items()))
            figures = [_write_bytes(folder / f"{name}.png", pngs[name])
                       for name in sorted(FIGURE_RUNS)]
            written[:] = tables + figures + runs

        write_or_keep(out, write_all, "tables, figures and runs", kind="folder")
    finally:
        if drawing is not None:
            drawing.close()
    print(side_by_side(rows))
    print(
        f"\nwrote {len(written)} files to {out}/: "
        + ", ".join(str(p.relative_to(out)) for p in written)
    )
    if args.view:
        from ..viewer import show_run  # the browser viewer (meshcat, tornado): only for --view

        show_run(study.runs["liu_zhu"])
    return 0
