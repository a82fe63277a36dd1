"""Table 2 of the study as CSV and as Markdown beside the paper's figures."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._io import write_text_atomic
from ..analysis.metrics import NEVER
from .study import APPROXIMATE, COLUMNS, PAPER_TABLE2

#: Relative difference above which table2.md flags a figure.
FLAG_ABOVE = 0.03

_DECIMALS = {"s": 3, "deg": 4, "N.m": 3}


def table2_csv(rows: dict[str, dict[str, float]]) -> str:
    """CSV with the header ``controller,adjust_1,...,peak_tau_2`` (units s, deg, deg, N.m)."""
    lines = ["controller," + ",".join(c for c, _ in COLUMNS)]
    for name, row in rows.items():
        vals = [f"{row[c]:.{_DECIMALS[u]}f}" for c, u in COLUMNS]
        lines.append(",".join([name, *vals]))
    return "\n".join(lines) + "\n"


def relative_difference(ours: float, paper: float | None) -> float:
    """(ours - paper) / |paper|; nan when the paper gives no figure."""
    if paper is None or not np.isfinite(ours):
        return float("nan")
    return (ours - paper) / abs(paper)


def _figure(value: float, unit: str, col: str) -> str:
    """A figure as the tables print it: an adjusting time that does not exist (|e_i| leaves the
    band until T: a NaN) is the word of the metrics tables, not "nan"; another missing figure
    is a dash."""
    if np.isfinite(value):
        return f"{value:.{_DECIMALS[unit]}f}"
    return NEVER if col.startswith("adjust") else "—"


def table2_markdown(rows: dict[str, dict[str, float]], duration: float) -> str:
    """Every figure beside the paper's Table 2 value, with the relative difference and flags."""
    out = [
        "# Table 2 reproduced",
        "",
        f"boundtrack's figures for the paper's 2-DOF study (T = {duration:g} s) beside Table 2 of "
        "Liu & Zhu (2009). Units: adjusting time s, overshoot and RMS deg, peak torque N.m. "
        f"Rows differing by more than {FLAG_ABOVE:.0%} from the paper are flagged **differs**; "
        "the peak torques are compared with the text's approximate figures (\"about 80 and 5 "
        'N.m", "about 45 N.m").',
        "",
        "| controller | figure | boundtrack | paper | relative difference | |",
        "|---|---|---:|---:|---:|---|",
    ]
    for name, row in rows.items():
        paper = PAPER_TABLE2.get(name, {})
        for col, unit in COLUMNS:
            ours = row[col]
            ref = paper.get(col)
            rel = relative_difference(ours, ref)
            ref_s = "—" if ref is None else (f"about {ref:g}" if col in APPROXIMATE else f"{ref:g}")
            rel_s = "—" if not np.isfinite(rel) else f"{rel:+.1%}"
            # a figure the run does not reach (never settles) differs from one the paper has
            differs = abs(rel) > FLAG_ABOVE if np.isfinite(rel) else (
                ref is not None and not np.isfinite(ours))
            flag = "**differs**" if differs else ""
            out.append(f"| {name} | {col} [{unit}] | {_figure(ours, unit, col)} | {ref_s} | "
                       f"{rel_s} | {flag} |")
    out += [
        "",
        "How the figures are read: adjusting time = the time after which |e_i| stays within "
        f"+-0.02 deg until T ('{NEVER}': not within T, as in a run shorter than the "
        "controller's settling); overshoot = the largest error of opposite sign to e_i(0) after "
        "the first zero crossing; RMS by Eqs. (41)-(42) (trapezoidal rule on the 1 kHz output "
        "grid); peak torque = max |tau_i| on that grid. See boundtrack.analysis.metrics.",
        "",
    ]
    return "\n".join(out)


def write_tables(
    rows: dict[str, dict[str, float]], out_dir: str | os.PathLike[str], duration: float
) -> list[Path]:
    out = Path(out_dir)
    return [
        write_text_atomic(out / "table2.csv", table2_csv(rows)),
        write_text_atomic(out / "table2.md", table2_markdown(rows, duration)),
    ]


def side_by_side(rows: dict[str, dict[str, float]]) -> str:
    """A terminal table: each figure, ours / paper."""
    names = list(rows)
    width = 22
    head = f"{'figure':<18}" + "".join(f"{n:>{width}}" for n in names)
    sub = f"{'':<18}" + "".join(f"{'boundtrack / paper':>{width}}" for _ in names)
    lines = [head, sub]
    for col, unit in COLUMNS:
        cells = []
        for n in names:
            ref = PAPER_TABLE2.get(n, {}).get(col)
            ref_s = "—" if ref is None else f"{ref:g}"
            cells.append(f"{_figure(rows[n][col], unit, col)} / {ref_s}".rjust(width))
        lines.append(f"{col + ' [' + unit + ']':<18}" + "".join(cells))
    return "\n".join(lines)
