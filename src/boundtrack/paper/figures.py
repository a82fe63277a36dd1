"""Counterparts of the paper's Figs. 1-5 (matplotlib, written atomically as PNG).

Angles in the figures are in degrees and torques in N.m, as in the paper. Symbols are set in
matplotlib's mathtext ($K_{\\xi}$, $\\tau_{1M}$, $q_d$, $\\sigma$). Each ``figN`` draws its figure
and returns the matplotlib ``Figure``; :func:`write_figures` writes them.

What the drawing adds to the paper's own figures so that nothing hides: Figs. 2 and 4 carry a
zoomed inset of the sub-degree tail (where the controllers differ), with the +-0.02 deg band of
the adjusting time; Fig. 3 draws q_d dashed over q, with the error beneath; Fig. 5 draws the two
bounded laws over L-O's (whose transient would otherwise cover them) and labels +-tau_iM. The
legends sit outside the panels, so they cover no data.

The margins are fixed (:func:`_margins`, in inches, room for the widest tick labels, the
two-line joint labels, the title and the legend row) rather than found by a layout engine, so each
figure is drawn once, when it is written. :func:`render_figures` draws each figure as soon as
the runs it shows exist (``boundtrack reproduce`` does so in a second process while the runs
simulate, :mod:`boundtrack.paper.background`).
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .._plotting import pyplot, save_figure, savefig_options
from ..analysis.metrics import PAPER_BAND
from ..control.saturation import get_saturation
from ..sim.run import Run
from .study import CONTROLLERS, ERROR_GAINS, FIG2_ERROR_GAINS, LABELS, Study

#: A run of the study by its key in :func:`~boundtrack.paper.study.run_study`'s ``done``: the
#: controller's name (Table 2's runs) or Fig. 2's error gains (its other two).
RunKey = str | tuple[float, float]
#: The runs each figure shows, in the order :func:`render_figures` draws them when all are there.
FIGURE_RUNS: dict[str, tuple[RunKey, ...]] = {
    "fig1": (),
    "fig3": ("liu_zhu",),
    "fig4": CONTROLLERS,
    "fig5": CONTROLLERS,
    "fig2": ("liu_zhu", *(eg for eg in FIG2_ERROR_GAINS if eg != ERROR_GAINS)),
}

COLORS = {"liu_zhu": "tab:blue", "msc": "tab:green", "loria_ortega": "tab:red"}
DPI = 130  # [dots per inch] of the PNG figures
#: Margins [in]: left of the panels (tick labels and two-line y labels), right, above (title)
#: and below (time label and one legend row); gap between stacked panels.
LEFT, RIGHT, TOP, BOTTOM, GAP = 0.9, 0.15, 0.4, 0.8, 0.15
#: The tail a zoomed inset shows: from when every curve is within this many degrees for good.
TAIL_DEG = 0.25
#: Fig. 5 draws the controllers in this order: L-O's first, the bounded laws over it.
FIG5_ORDER = ("loria_ortega", "msc", "liu_zhu")
FIG5_ZOOM = 0.05  # [s] the right column of Fig. 5


def _margins(fig, left: float = LEFT, right: float = RIGHT, top: float = TOP,  # type: ignore[no-untyped-def]
             bottom: float = BOTTOM, hspace: float = GAP, wspace: float = 0.0) -> None:
    """Place the figure's grid of panels with these margins and gaps [in]."""
    width, height = fig.get_size_inches()
    grid = fig.axes[0].get_subplotspec().get_gridspec()
    nrows, ncols = grid.get_geometry()
    inner_h, inner_w = height - top - bottom, width - left - right
    mean_h = (inner_h - (nrows - 1) * hspace) / nrows  # subplots_adjust: gaps / mean size
    mean_w = (inner_w - (ncols - 1) * wspace) / ncols
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height,
                        top=1 - top / height, hspace=hspace / mean_h, wspace=wspace / mean_w)


def _suptitle(fig, title: str) -> None:  # type: ignore[no-untyped-def]
    """The figure's title, 0.08 in below its top edge (in the top margin, above the panels)."""
    fig.suptitle(title, y=1 - 0.08 / fig.get_size_inches()[1], va="top")


def fig1() -> Any:
    """Fig. 1: arctan(sigma x) for sigma = 1, 3, 10, and tanh x."""
    plt = pyplot()
    x = np.linspace(-3, 3, 1201)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    _margins(fig, left=0.8, bottom=0.55)
    atan, tanh = get_saturation("atan"), get_saturation("tanh")
    for s, ls in ((1.0, "-"), (3.0, "--"), (10.0, "-.")):
        ax.plot(x, atan(x, np.full_like(x, s)), ls, label=rf"$\arctan(\sigma x)$, $\sigma = {s:g}$")
    ax.plot(x, tanh(x, np.ones_like(x)), ":", color="k", label=r"$\tanh x$")
    for p, name in ((np.pi / 2, r"$\pm p = \pm\pi/2$ (arctan)"), (1.0, r"$\pm p = \pm 1$ (tanh)")):
        ax.axhline(p, color="0.6", lw=0.7)
        ax.axhline(-p, color="0.6", lw=0.7)
        ax.text(-2.95, p, name, va="bottom", fontsize=8, color="0.3")
    ax.set_ylim(-1.85, 1.85)
    ax.set_xlabel("$x$")
    ax.set_ylabel(r"$\mathrm{Sat}(x, \sigma)$")
    ax.set_title(r"Fig. 1  Saturation functions $\arctan(\sigma x)$ and $\tanh x$")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _two_joint_plot(title: str, symbol: str, ratios: tuple[float, ...] = (1.0,)):  # type: ignore[no-untyped-def]
    """A figure with one group of stacked panels per joint (shared time axis); ``symbol`` is
    the mathtext of the first panel's quantity, with ``{j}`` for the joint's index."""
    plt = pyplot()
    fig, axes = plt.subplots(2 * len(ratios), 1, figsize=(7.4, 3.9 * sum(ratios) + 1.0),
                             sharex=True, gridspec_kw={"height_ratios": list(ratios) * 2})
    _margins(fig)
    groups = [axes[: len(ratios)], axes[len(ratios):]]
    _suptitle(fig, title)
    for j, (group, tag) in enumerate(zip(groups, ("(a) 1st joint", "(b) 2nd joint"))):
        group[0].set_ylabel(f"{tag}\n{symbol.format(j=j + 1)} [deg]")
        for ax in group:
            ax.grid(alpha=0.3)
    axes[-1].set_xlabel("$t$ [s]")
    return fig, groups


def _legend_below(fig, axes) -> None:  # type: ignore[no-untyped-def]
    """One legend for the figure, below the panels (it covers no data)."""
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncols=min(len(labels), 4), fontsize=8,
               frameon=False)


def _tail_inset(ax, curves: list[tuple[np.ndarray, np.ndarray, dict[str, Any]]]) -> Any:  # type: ignore[no-untyped-def]
    """A zoomed inset (upper right, over the empty tail of the panel) of the curves (t [s], e
    [deg], style) from when all are within TAIL_DEG for good (at most the last fifth of the
    run), with the +-0.02 deg band of the adjusting time."""
    start = min(float(t[0]) for t, _, _ in curves)
    end = max(float(t[-1]) for t, _, _ in curves)
    t0 = start
    for t, e, _ in curves:
        out = np.flatnonzero(np.abs(e) > TAIL_DEG)
        if out.size:
            t0 = max(t0, float(t[min(out[-1] + 1, t.size - 1)]))
    t0 = min(t0, start + 0.8 * (end - start))  # a run too short to settle: its last fifth
    ins = ax.inset_axes([0.43, 0.4, 0.55, 0.5])
    top = 0.0
    for t, e, style in curves:
        sel = t >= t0
        ins.plot(t[sel], e[sel], **style)
        top = max(top, float(np.max(np.abs(e[sel]))))
    band = float(np.rad2deg(PAPER_BAND))
    ins.axhspan(-band, band, color="tab:green", alpha=0.2, lw=0)
    ins.set_xlim(t0, end)
    ins.set_ylim(-1.15 * max(top, band), 1.15 * max(top, band))
    ins.tick_params(labelsize=7)
    ins.grid(alpha=0.3)
    ins.set_title(rf"zoom: $t \geq$ {t0:.2g} s (band $\pm${band:g}°)", fontsize=7, pad=2)
    return ins


def _error_figure(title: str, series: list[tuple[Run, str, dict[str, Any]]]):  # type: ignore[no-untyped-def]
    """Errors of several runs per joint [deg], each panel with its tail inset."""
    fig, groups = _two_joint_plot(title, "$e_{j}$")
    for j, (ax,) in enumerate(groups):
        curves = [(run.t, np.rad2deg(run.e[:, j]), style) for run, _, style in series]
        for (t, e, style), (_, label, _) in zip(curves, series):
            ax.plot(t, e, label=label, **style)
        _tail_inset(ax, curves)
    return fig, groups


def fig2(fig2_runs: dict[tuple[float, float], Run]) -> Any:
    """Fig. 2: liu_zhu's tracking errors for K_e = K_xi = diag{2,1}, diag{3,2}, diag{5,1.5}."""
    series = [(fig2_runs[eg], rf"$K_e = K_{{\xi}} = \mathrm{{diag}}\{{{eg[0]:g}, {eg[1]:g}\}}$",
               {"lw": 1.1, "color": f"C{k}"}) for k, eg in enumerate(FIG2_ERROR_GAINS)]
    fig, groups = _error_figure(
        r"Fig. 2  Tracking errors for three error-gain matrices ($K_e = K_{\xi}$)", series)
    _legend_below(fig, groups[0])
    return fig


def fig3(run: Run) -> Any:
    """Fig. 3: trajectory tracking of the proposed controller, q and q_d per joint, and the
    error beneath."""
    fig, groups = _two_joint_plot(
        r"Fig. 3  Trajectory tracking, proposed controller ($K_e = K_{\xi}$ = diag{3, 2})",
        "$q_{j}$, $q_{{d{j}}}$", ratios=(2.0, 1.0))
    for j, (top, low) in enumerate(groups):
        top.plot(run.t, np.rad2deg(run.q[:, j]), color=COLORS["liu_zhu"], lw=2.4, alpha=0.6,
                 label="actual $q$")
        top.plot(run.t, np.rad2deg(run.q_des[:, j]), "k--", lw=1.0, label="desired $q_d$")
        low.plot(run.t, np.rad2deg(run.e[:, j]), color=COLORS["liu_zhu"], lw=1.0,
                 label="error $e = q_d - q$")
        low.axhline(0.0, color="0.5", lw=0.6)
        low.set_ylabel(f"$e_{j + 1}$ [deg]")
    handles = [h for ax in groups[0] for h in ax.get_legend_handles_labels()[0]]
    fig.legend(handles=handles, loc="lower center", ncols=3, fontsize=8, frameon=False)
    return fig


def fig4(runs: dict[str, Run]) -> Any:
    """Fig. 4: tracking errors of the three controllers."""
    series = [(run, LABELS.get(name, name), {"lw": 1.0, "color": COLORS.get(name)})
              for name, run in runs.items()]
    fig, groups = _error_figure("Fig. 4  Comparison of tracking errors", series)
    _legend_below(fig, groups[0])
    return fig


def _limit_lines(ax, lim: float, j: int, label: bool) -> None:  # type: ignore[no-untyped-def]
    """+-tau_jM as dotted lines, labelled at the right end when ``label``."""
    for sign in (1.0, -1.0):
        ax.axhline(sign * lim, color="k", ls=":", lw=1.0)
        if label:
            text = rf"${'+' if sign > 0 else '-'}\tau_{{{j + 1}M}} = {sign * lim:g}$ N.m"
            ax.text(0.99, sign * lim, text, transform=ax.get_yaxis_transform(), ha="right",
                    va="bottom" if sign > 0 else "top", fontsize=8)


def fig5(runs: dict[str, Run], effort_limit: np.ndarray) -> Any:
    """Fig. 5: torque inputs of the three controllers, with the limits +-tau_iM.

    The right column zooms into the first 50 ms, where L-O's transient is. The bounded laws are
    drawn over L-O's, liu_zhu thin over msc's wider line, so none hides another.
    """
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10.5, 6.8), sharex="col", sharey="row",
                             gridspec_kw={"width_ratios": [2.2, 1]})
    _margins(fig, wspace=0.2)
    _suptitle(fig, f"Fig. 5  Comparison of torque inputs (right: the first {1e3 * FIG5_ZOOM:g} ms)")
    order = [n for n in FIG5_ORDER if n in runs] + [n for n in runs if n not in FIG5_ORDER]
    widths = {"msc": 2.4}
    for j in range(2):
        lim = float(effort_limit[j])
        for k, ax in enumerate(axes[j]):
            for name in order:
                run = runs[name]
                sel = slice(None) if k == 0 else run.t <= FIG5_ZOOM
                ax.plot(run.t[sel], run.tau[sel, j], color=COLORS.get(name),
                        lw=widths.get(name, 1.0), label=LABELS.get(name, name))
            _limit_lines(ax, lim, j, label=k == 0)
            ax.grid(alpha=0.3)
        low, high = axes[j][0].get_ylim()
        axes[j][0].set_ylim(min(low, -1.25 * lim), max(high, 1.25 * lim))
        axes[j][0].set_ylabel(rf"({'ab'[j]}) {('1st', '2nd')[j]} joint" + "\n"
                              + rf"$\tau_{j + 1}$ [N.m]")
    axes[1][0].set_xlabel("$t$ [s]")
    axes[1][1].set_xlabel("$t$ [s]")
    line = plt.Line2D
    handles = [line([], [], color=COLORS.get(n), lw=widths.get(n, 1.0), label=LABELS.get(n, n))
               for n in runs]  # in the paper's order
    handles.append(line([], [], color="k", ls=":", lw=1.0, label=r"$\pm\tau_{iM}$ (limits)"))
    fig.legend(handles=handles, loc="lower center", ncols=4, fontsize=8, frameon=False)
    return fig


def draw(name: str, runs: dict[RunKey, Run]) -> Any:
    """Figure ``name`` ("fig1" ... "fig5") from the study's runs by key (:data:`RunKey`; those
    of :data:`FIGURE_RUNS` at least)."""
    if name == "fig1":
        return fig1()
    table = {c: runs[c] for c in CONTROLLERS if c in runs}
    if name == "fig2":
        return fig2({eg: runs["liu_zhu" if eg == ERROR_GAINS else eg] for eg in FIG2_ERROR_GAINS})
    if name == "fig3":
        return fig3(runs["liu_zhu"])
    if name == "fig4":
        return fig4(table)
    limit = np.array(runs["liu_zhu"].metadata["effort_limit"], dtype=float)
    return fig5(table, limit)


def study_runs(study: Study) -> dict[RunKey, Run]:
    """The study's runs by key (:data:`RunKey`)."""
    return {**study.runs, **{eg: r for eg, r in study.fig2_runs.items() if eg != ERROR_GAINS}}


def png_bytes(fig: Any, dpi: int = DPI) -> bytes:
    """The figure as PNG at ``dpi`` (what :func:`~boundtrack._plotting.save_figure` writes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, **savefig_options("png"))
    return buf.getvalue()


def render_figures(runs: Iterable[tuple[RunKey, Run]],
                   names: Iterable[str] | None = None) -> Iterator[tuple[str, bytes]]:
    """(name, PNG) of the figures ``names`` (every one of :data:`FIGURE_RUNS` by default), each
    drawn as soon as the runs it shows have come from ``runs`` ((key, run) pairs in any order):
    a figure that shows no run (fig1) before the first run is taken."""
    have: dict[RunKey, Run] = {}
    todo = {n: FIGURE_RUNS[n] for n in (FIGURE_RUNS if names is None else names)}
    arrivals = iter(runs)
    while todo:
        for name in [n for n, keys in todo.items() if all(k in have for k in keys)]:
            del todo[name]
            yield name, png_bytes(draw(name, have))
        if todo:
            try:
                key, run = next(arrivals)
            except StopIteration:
                missing = sorted({str(k) for keys in todo.values() for k in keys} - set(map(
                    str, have)))
                raise ValueError(f"the study's runs ended without {', '.join(missing)}") from None
            have[key] = run


def write_figures(study: Study, out_dir: str | os.PathLike[str]) -> list[Path]:
    """fig1.png ... fig5.png of the study into ``out_dir``."""
    out = Path(out_dir)
    runs = study_runs(study)
    return [save_figure(draw(f"fig{k}", runs), out / f"fig{k}.png", DPI) for k in range(1, 6)]
