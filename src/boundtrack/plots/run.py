"""Figures of one or more runs: the error with its settling band, q against q_d, the torque
against +-tau_M, and the filter output xi against the true velocity error.

:func:`run_figures` draws the four figures of :data:`FIGURES` and returns the matplotlib
``Figure`` objects; :func:`save_run_figures` writes them, one file per figure (PNG, SVG or PDF).

Each figure has one panel per joint (two columns beyond three joints), in the joint's own units:
positions in rad or m, velocities in rad/s or m/s, efforts in N.m or N, after the run's
``metadata["joint_units"]`` (a run without it is taken as all revolute). Several runs of one arm
are drawn on the same panels, one colour each, for comparison.

- ``error``: e_i = q_di - q_i [rad or m] on a symmetric-log axis that is linear inside the
  settling band (+-0.02 deg for revolute joints, +-0.1 mm for prismatic ones, as
  :mod:`boundtrack.analysis.metrics` counts the adjusting time), so both the initial transient
  and the sub-band tail are readable; a dotted line marks when each run settles.
- ``tracking``: q_i (solid) and q_di (dashed, drawn on top) with the error beneath, so q_d is
  not hidden under q.
- ``torque``: tau_i [N.m or N] with +-tau_iM from ``metadata["effort_limit"]`` and the certified
  bound of |tau_i| from ``metadata["certified_bound"]`` (``boundtrack track`` records it for
  controllers whose law is bounded, Eqs. (15)-(16)). A panel title says so when a run records
  neither, and calls a bound above tau_iM what it is (the gains are not certified); a bound
  more than OFF_SCALE times the torques and limits is named there rather than drawn.
- ``filter``: the filter output xi_i (solid) against the true velocity error
  q̇_di - q̇_i (dashed) [rad/s or m/s]. The scale is set by the velocity error and by xi after
  its initial lag of a few 1/U_i; a peak of xi beyond it (xi(0) = U e(0) with r(0) = 0) is
  stated in the panel title.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._plotting import pyplot, save_figure
from ..analysis.metrics import adjusting_time, joint_units, settling_bands
from ..errors import InputError
from ..sim.run import Run
from .names import FORMATS

#: The figures of a run, in the order they are drawn and written.
DPI = 130  # [dots per inch] of PNG files
PALETTE = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
#: Colours of the paper's controllers, shared with the paper's figures.
CONTROLLER_COLORS = {"liu_zhu": "tab:blue", "msc": "tab:green", "loria_ortega": "tab:red"}
#: Font sizes [pt] of a figure's title and of its panels' titles.
TITLE_SIZE, PANEL_TITLE_SIZE = 11, 9
#: Filter time constants 1/U_i [s] skipped when the filter panel's scale is chosen.
FILTER_LAGS = 5.0
#: A certified bound above this many times the larger of the torques and the limits drawn is
#: named in its panel's title (off scale) instead of drawn: the panel keeps the torques' scale.
OFF_SCALE = 3.0


def run_figures(runs: Sequence[Run], labels: Sequence[str] | None = None) -> dict[str, Any]:
    """The figures of :data:`FIGURES` for ``runs`` (one arm), keyed by name.

    ``labels`` name the runs in the legends (default: each run's controller). Runs of different
    arms (joint names or units) are refused with an :class:`InputError` naming them.
    """
    runs = list(runs)
    if not runs:
        raise InputError("no run to plot; give at least one run (.npz file)")
    labels = list(labels) if labels is not None else [_controller(r) or f"run {k + 1}"
                                                      for k, r in enumerate(runs)]
    if len(labels) != len(runs):
        raise InputError(f"{len(labels)} labels for {len(runs)} runs; give one label per run")
    _check_same_arm(runs, labels)
    colors = _colors(runs)
    notes = _run_notes(runs, labels)
    runs = [_finite(r) for r in runs]
    figures = {
        "error": _error_figure(runs, labels, colors),
        "tracking": _tracking_figure(runs, labels, colors),
        "torque": _torque_figure(runs, labels, colors),
        "filter": _filter_figure(runs, labels, colors),
    }
    for fig in figures.values():
        _time_axis(fig, runs)
        _fit_titles(fig, notes)
    return figures


def save_run_figures(
    figures: dict[str, Any], out_dir: str | os.PathLike[str], stem: str, fmt: str = "png"
) -> list[Path]:
    """Write each figure to ``out_dir/<stem>_<name>.<fmt>`` atomically; return the paths.

    ``fmt`` is one of :data:`FORMATS`. The figures are closed once written (their objects, axes
    and texts stay readable).
    """
    if fmt not in FORMATS:
        raise InputError(f"figure format {fmt!r} is not one of {', '.join(FORMATS)}")
    out = Path(out_dir)
    return [save_figure(fig, out / f"{stem}_{name}.{fmt}", DPI) for name, fig in figures.items()]


# --------------------------------------------------------------------------------------------
# what the runs share
# --------------------------------------------------------------------------------------------


def _controller(run: Run) -> str:
    ctrl = run.metadata.get("controller")
    return str(ctrl.get("name", "")) if isinstance(ctrl, dict) else ""


def _check_same_arm(runs: list[Run], labels: list[str]) -> None:
    first, units = runs[0], joint_units(runs[0])
    for run, label in zip(runs[1:], labels[1:]):
        if run.joint_names != first.joint_names or joint_units(run) != units:
            raise InputError(
                f"{label}: its joints ({', '.join(run.joint_names)}) are not those of "
                f"{labels[0]} ({', '.join(first.joint_names)}); runs drawn on one figure must "
                "be of the same arm: plot each arm's runs on their own (one boundtrack plot "
                "per arm)"
            )


def _colors(runs: list[Run]) -> list[str]:
    """The paper's controller colours when every run is a distinct one of them, else a cycle."""
    names = [_controller(r) for r in runs]
    if len(set(names)) == len(names) and all(n in CONTROLLER_COLORS for n in names):
        return [CONTROLLER_COLORS[n] for n in names]
    return [PALETTE[k % len(PALETTE)] for k in range(len(runs))]


def _per_joint(run: Run, key: str) -> np.ndarray | None:
    """``metadata[key]`` as one finite-or-nan number per joint, or None when not recorded."""
    values = run.metadata.get(key)
    if not isinstance(values, list) or len(values) != run.dof:
        return None
    out = [float(x) if isinstance(x, int | float) and not isinstance(x, bool) else math.nan
           for x in values]
    arr = np.array(out)
    return arr if np.isfinite(arr).any() else None


def _text(s: str) -> str:
    """Plain text for a figure: a '$' in a joint or file name must not start mathtext."""
    return s.replace("$", r"\$")


def _effort_unit(unit: str) -> str:
    return "N" if unit == "m" else "N.m"


def _run_notes(runs: list[Run], labels: list[str]) -> list[str]:
    """What a reader must know beside the curves: a run that stopped early (where and why), one
    sample only, samples that are not finite (not drawn)."""
    notes = []
    for run, label in zip(runs, labels):
        name = _text(label)
        if not run.success:
            planned = _planned(run)
            of = f" of {planned:g} s" if planned is not None else ""
            why = f": {_text(run.message)}" if run.message else ""
            notes.append(f"{name} stopped early (last sample at {_at(run.t[-1])}{of}){why}")
        elif run.t.size == 1:
            notes.append(f"{name} has one sample, at {_at(run.t[0])}")
        bad = [(k, np.flatnonzero(~np.isfinite(getattr(run, k)).all(axis=1))) for k in _SERIES]
        bad = [(k, rows) for k, rows in bad if rows.size]
        if bad:
            rows = np.unique(np.concatenate([r for _, r in bad]))
            notes.append(f"{name}: {', '.join(_SYMBOLS[k] for k, _ in bad)} not finite (NaN or "
                         f"inf) at {rows.size} of {run.t.size} samples, the first at "
                         f"{_at(run.t[rows[0]])} (not drawn)")
    return notes


def _planned(run: Run) -> float | None:
    """The duration [s] the run was asked for (its metadata), None where none is recorded."""
    planned = run.metadata.get("duration")
    if isinstance(planned, int | float) and not isinstance(planned, bool) and math.isfinite(
            planned):
        return float(planned)
    return None


def _at(t: float) -> str:
    """'t = 1.5 s' with no-break spaces: a wrapped title keeps it on one line."""
    return f"t\u00a0=\u00a0{t:.4g}\u00a0s"


#: The arrays of a run the figures draw, and their symbols in the figures' notes.
_SERIES = ("q", "v", "q_des", "qd_des", "e", "xi", "tau")
_SYMBOLS = {"q": "$q$", "v": r"$\dot q$", "q_des": "$q_d$", "qd_des": r"$\dot q_d$",
            "e": "$e$", "xi": r"$\xi$", "tau": r"$\tau$"}


def _finite(run: Run) -> Run:
    """``run`` with every NaN or inf sample made NaN: not drawn, and left out of the scales."""
    if all(np.isfinite(getattr(run, k)).all() for k in _SERIES):
        return run
    return dataclasses.replace(run, **{
        k: np.where(np.isfinite(getattr(run, k)), getattr(run, k), np.nan) for k in _SERIES})


def _peak(x: np.ndarray) -> float:
    """max |x| over its finite values, 0 when it has none."""
    a = np.abs(x[np.isfinite(x)])
    return float(a.max()) if a.size else 0.0


def _marks(run: Run) -> dict[str, Any]:
    """The style that makes a run of one sample visible (a line through one point is not)."""
    return {"marker": "o", "ms": 4, "clip_on": False} if run.t.size == 1 else {}


# --------------------------------------------------------------------------------------------
# layout
# --------------------------------------------------------------------------------------------


def _panels(n: int, ratios: tuple[float, ...] = (1.0,)):  # type: ignore[no-untyped-def]
    """A figure with one group of ``len(ratios)`` stacked axes per joint; groups in one column
    up to three joints, else two. Returns (figure, [[axes of joint i] ...])."""
    plt = pyplot()
    ncols = 1 if n <= 3 else 2
    nrows = -(-n // ncols)
    fig = plt.figure(figsize=(6.4 * ncols, nrows * 1.55 * sum(ratios) + 1.4),
                     layout="constrained")
    gs = fig.add_gridspec(nrows * len(ratios), ncols, height_ratios=list(ratios) * nrows)
    groups: list[list[Any]] = []
    shared = None
    for i in range(n):
        r, c = divmod(i, ncols)
        group = []
        for k in range(len(ratios)):
            ax = fig.add_subplot(gs[r * len(ratios) + k, c], sharex=shared)
            shared = shared or ax
            ax.grid(alpha=0.3)
            group.append(ax)
        last_in_column = i + ncols >= n
        for ax in group if not last_in_column else group[:-1]:
            ax.tick_params(labelbottom=False)  # the time axis is shared: labelled at the bottom
        if last_in_column:
            group[-1].set_xlabel("t [s]")
        groups.append(group)
    return fig, groups


def _finish(fig, title: str, handles: list[Any]) -> None:  # type: ignore[no-untyped-def]
    """Suptitle, and one legend below the panels (outside them: it covers no data)."""
    fig.suptitle(title, fontsize=TITLE_SIZE)
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 4),
               fontsize=8, frameon=False)


def _time_axis(fig, runs: list[Run]) -> None:  # type: ignore[no-untyped-def]
    """The time axis where matplotlib would put it at +-0.05 s about 0 (negative times): the
    runs' span when nothing finite is drawn, and for runs of one sample each from that sample
    to the planned end of the run (1 s when not recorded)."""
    start = min(float(r.t[0]) for r in runs)
    end = max(float(r.t[-1]) for r in runs)
    if end > start:
        if not any(np.isfinite(getattr(r, k)).any() for r in runs for k in _SERIES):
            fig.axes[0].set_xlim(start, end)
        return
    planned = _planned(runs[0])
    fig.axes[0].set_xlim(start, start + (planned if planned and planned > 0 else 1.0))


#: Width [in] a panel's title may take beside its axis' labels and ticks.
_LABEL_MARGIN = 0.8


def _fit_titles(fig, notes: list[str]) -> None:  # type: ignore[no-untyped-def]
    """Wrap the suptitle (with ``notes`` beneath it, one line each) to the figure's width and
    each panel's title to its column's, breaking at spaces outside mathtext, so none runs off
    the figure or into its neighbour."""
    fig_width = float(fig.get_figwidth())
    text = "\n".join([fig.get_suptitle(), *notes])
    fig.suptitle(wrap_to_width(fig, text, TITLE_SIZE, fig_width - 0.2), fontsize=TITLE_SIZE)
    for ax in fig.axes:
        title = ax.get_title(loc="left")
        if title:
            ncols = ax.get_subplotspec().get_gridspec().ncols
            ax.set_title(wrap_to_width(fig, title, PANEL_TITLE_SIZE,
                                       fig_width / ncols - _LABEL_MARGIN),
                         loc="left", fontsize=PANEL_TITLE_SIZE)


def wrap_to_width(fig, text: str, size: float, room: float) -> str:  # type: ignore[no-untyped-def]
    """``text`` with each of its lines broken at spaces outside mathtext so that none is wider
    than ``room`` [in] at ``size`` [pt] on ``fig`` (a word wider than that keeps its line)."""
    renderer = fig.canvas.get_renderer()
    probe = fig.text(0, 0, "")

    def width(line: str) -> float:  # [in]
        probe.set_text(line)
        probe.set_fontsize(size)
        return float(probe.get_window_extent(renderer).width) / fig.dpi

    lines = []
    for para in text.split("\n"):
        if width(para) <= room:
            lines.append(para)
            continue
        line = ""
        for word in _words(para):
            wider = f"{line} {word}" if line else word
            if line and width(wider) > room:
                lines.append(line)
                line = word
            else:
                line = wider
        lines.append(line)
    probe.remove()
    return "\n".join(lines)


def _words(text: str) -> list[str]:
    """``text`` split at spaces outside ``$...$`` (an escaped ``\\$`` opens no mathtext)."""
    words, word, math_mode, prev = [], "", False, ""
    for ch in text:
        if ch == "$" and prev != "\\":
            math_mode = not math_mode
        if ch == " " and not math_mode:
            if word:
                words.append(word)
            word = ""
        else:
            word += ch
        prev = ch
    if word:
        words.append(word)
    return words


def _run_handles(labels: list[str], colors: list[str], **style: Any) -> list[Any]:
    return [pyplot().Line2D([], [], color=c, lw=_lw(k, len(labels), 1.2), label=_text(lab),
                            **style) for k, (lab, c) in enumerate(zip(labels, colors))]


def _lw(k: int, n: int, base: float) -> float:
    """Line width of run k of n: the first widest, so runs that coincide all stay visible."""
    return base + 0.7 * (n - 1 - k)


def _line(label: str, **style: Any) -> Any:
    return pyplot().Line2D([], [], label=label, **style)


def _robot(runs: list[Run]) -> str:
    return _text(str(runs[0].metadata.get("robot", "run")))


# --------------------------------------------------------------------------------------------
# the four figures
# --------------------------------------------------------------------------------------------


def _band_label(units: list[str], bands: np.ndarray) -> str:
    parts = []
    for u, b in sorted(set(zip(units, bands.tolist()))):
        rad = f"{b:.2e}".replace("e-0", "e-")
        parts.append(f"{b * 1e3:g} mm" if u == "m" else f"{np.rad2deg(b):g}° = {rad} rad")
    return r"settling band $\pm$" + r", $\pm$".join(parts)


def _settles(times: list[float]) -> str:
    words = [f"{t:.3g} s" if np.isfinite(t) else "never" for t in times]
    if len(words) == 1:
        return f"settles at {words[0]}" if np.isfinite(times[0]) else "never settles in the band"
    return "settles at: " + ", ".join(words)


def _symlog(ax, band: float, top: float) -> None:  # type: ignore[no-untyped-def]
    """A symmetric-log y axis linear inside +-band, ticked at 0 and at whole decades clear of
    the band (every other decade beyond four)."""
    ax.set_yscale("symlog", linthresh=band, linscale=0.8)
    low = math.ceil(math.log10(2.5 * band))
    high = math.floor(math.log10(top)) if top > 0 and math.isfinite(top) else low
    decades = [10.0**k for k in range(low, max(low, high) + 1)]
    if len(decades) > 4:
        decades = decades[::-1][::2][::-1]
    ax.set_yticks([-d for d in reversed(decades)] + [0.0] + decades)


def _error_figure(runs: list[Run], labels: list[str], colors: list[str]):  # type: ignore[no-untyped-def]
    units = joint_units(runs[0])
    bands = settling_bands(units)
    settle = [adjusting_time(r, bands) for r in runs]
    fig, groups = _panels(runs[0].dof)
    for i, (ax,) in enumerate(groups):
        ax.axhspan(-bands[i], bands[i], color="tab:green", alpha=0.18, lw=0)
        for k, (run, c) in enumerate(zip(runs, colors)):
            ax.plot(run.t, run.e[:, i], color=c, lw=_lw(k, len(runs), 1.1), **_marks(run))
        for s, c in zip(settle, colors):
            if np.isfinite(s[i]):
                ax.axvline(s[i], color=c, ls=":", lw=1.1)
        _symlog(ax, float(bands[i]), max(_peak(r.e[:, i]) for r in runs))
        ax.set_ylabel(f"$e_{{{i + 1}}}$ [{units[i]}]")
        ax.set_title(f"{_text(runs[0].joint_names[i])}: {_settles([s[i] for s in settle])}",
                     loc="left", fontsize=PANEL_TITLE_SIZE)
    handles = _run_handles(labels, colors) + [
        _line(_band_label(units, bands), color="tab:green", alpha=0.4, lw=6)]
    if any(np.isfinite(s).any() for s in settle):  # only for a line that is drawn
        handles.append(_line("settled (stays in the band)", color="0.3", ls=":", lw=1.1))
    _finish(fig, f"{_robot(runs)}: tracking error $e = q_d - q$ "
            "(symmetric log scale, linear inside the band)", handles)
    return fig


def _same_desired(runs: list[Run]) -> list[bool]:
    """Per run, whether its q_d is the first run's (then it is drawn once)."""
    ref = runs[0]
    return [r.t.shape == ref.t.shape and np.allclose(r.t, ref.t)
            and np.allclose(r.q_des, ref.q_des, equal_nan=True) for r in runs]


def _tracking_figure(runs: list[Run], labels: list[str], colors: list[str]):  # type: ignore[no-untyped-def]
    units = joint_units(runs[0])
    same = _same_desired(runs)
    fig, groups = _panels(runs[0].dof, ratios=(2.0, 1.0))
    for i, (top, low) in enumerate(groups):
        for k, (run, c, s) in enumerate(zip(runs, colors, same)):
            top.plot(run.t, run.q[:, i], color=c, lw=_lw(k, len(runs), 2.2), alpha=0.75,
                     zorder=2, **_marks(run))
            if not s or run is runs[0]:
                top.plot(run.t, run.q_des[:, i], color="k" if s else c, ls="--", lw=1.0,
                         zorder=3, **_marks(run))
            low.plot(run.t, run.e[:, i], color=c, lw=_lw(k, len(runs), 1.0), **_marks(run))
        low.axhline(0.0, color="0.5", lw=0.6)
        top.set_ylabel(f"$q_{{{i + 1}}}$, $q_{{d,{i + 1}}}$ [{units[i]}]")
        low.set_ylabel(f"$e_{{{i + 1}}}$ [{units[i]}]")
        top.set_title(_text(runs[0].joint_names[i]), loc="left", fontsize=PANEL_TITLE_SIZE)
    handles = _run_handles(labels, colors) + [
        _line("$q$ (solid, per run)", color="0.4", lw=2.2, alpha=0.75),
        _line("$q_d$ (dashed, on top)", color="k", ls="--", lw=1.0),
    ]
    _finish(fig, f"{_robot(runs)}: joint positions $q$ against the desired $q_d$, "
            "error $e = q_d - q$ beneath", handles)
    return fig


def _limits_title(name: str, i: int, unit: str, limits: list[float],
                  bounds: list[tuple[float, float]], off: list[float]) -> str:
    """Joint i's panel title: its limits, and each run's bound of Eqs. (15)-(16) (with the
    run's limit, NaN if none) as certified (not above the limit) or not, ``off`` those not drawn."""
    head = f"{_text(name)}: "
    if limits:
        values = ", ".join(f"{x:g}" for x in dict.fromkeys(limits))
        head += rf"$\tau_{{{i + 1}M}}$ = {values} {unit}"
    else:
        head += "no effort limit recorded in the run"
    if not bounds:
        return head + "; no certified bound recorded"
    within = list(dict.fromkeys(b for b, lim in bounds if not b > lim))
    above = list(dict.fromkeys(b for b, lim in bounds if b > lim))
    if within:
        values = ", ".join(f"{x:.4g}" for x in within)
        head += rf"; certified $|\tau_{{{i + 1}}}| \leq$ {values} {unit}"
    if above:
        values = ", ".join(f"{x:.4g} {unit}" + (" (off scale)" if x in off else "")
                           for x in above)
        head += rf"; bound {values} above $\tau_{{{i + 1}M}}$: gains not certified"
    return head


def _levels(ax, values: list[float], colors: list[str], ls: str) -> list[float]:  # type: ignore[no-untyped-def]
    """Draw +-v of each run's value (black when every run has the same); return the values."""
    finite = [v for v in values if np.isfinite(v)]
    shared = len(finite) == len(values) and len(set(finite)) == 1
    for v, c in zip(values, colors):
        if np.isfinite(v):
            for sign in (1.0, -1.0):
                ax.axhline(sign * v, color="k" if shared else c, ls=ls, lw=1.1)
    return list(dict.fromkeys(finite))


def _torque_figure(runs: list[Run], labels: list[str], colors: list[str]):  # type: ignore[no-untyped-def]
    units = [_effort_unit(u) for u in joint_units(runs[0])]
    limits = [_per_joint(r, "effort_limit") for r in runs]
    bounds = [_per_joint(r, "certified_bound") for r in runs]
    fig, groups = _panels(runs[0].dof)
    for i, (ax,) in enumerate(groups):
        for k, (run, c) in enumerate(zip(runs, colors)):
            ax.plot(run.t, run.tau[:, i], color=c, lw=_lw(k, len(runs), 1.0), **_marks(run))
        lim_i = [math.nan if a is None else a[i] for a in limits]
        lims = _levels(ax, lim_i, colors, ":")
        bnd_i = [math.nan if a is None else a[i] for a in bounds]
        # a bound far above the torques and the limits (gains Eq. (16) does not certify) would
        # flatten them against zero: it is named in the title instead of drawn
        scale = max([*lims, *(_peak(run.tau[:, i]) for run in runs)], default=0.0)
        off = [b for b in bnd_i if scale > 0 and b > OFF_SCALE * scale]
        _levels(ax, [math.nan if b in off else b for b in bnd_i], colors, "-.")
        ax.set_ylabel(rf"$\tau_{{{i + 1}}}$ [{units[i]}]")
        ax.set_title(_limits_title(runs[0].joint_names[i], i, units[i], lims,
                                   [(b, lim) for b, lim in zip(bnd_i, lim_i) if np.isfinite(b)],
                                   off), loc="left", fontsize=PANEL_TITLE_SIZE)
    clipped = [_text(lab) for run, lab in zip(runs, labels) if run.metadata.get("clip") is True]
    clip = ("" if not clipped else "; torque clipped at it" if len(clipped) == len(runs)
            else f"; torque clipped at it in {', '.join(clipped)}")
    handles = _run_handles(labels, colors) + [
        _line(rf"$\pm\tau_M$ (effort limit{clip})", color="k", ls=":", lw=1.1)]
    if any(b is not None for b in bounds):
        handles.append(_line(r"$\pm$ certified bound, Eqs. (15)-(16)", color="k", ls="-.",
                             lw=1.1))
    linear = [u == "m" for u in joint_units(runs[0])]
    what = "force" if all(linear) else "torque (force)" if any(linear) else "torque"
    _finish(fig, f"{_robot(runs)}: applied {what} $\\tau$ against its limits", handles)
    return fig


def _lag(run: Run, i: int) -> float:
    """Joint i's filter lag FILTER_LAGS / U_i [s], or 2 % of the run when U is not recorded."""
    ctrl = run.metadata.get("controller")
    gains = ctrl.get("gains") if isinstance(ctrl, dict) else None
    u = gains.get("u") if isinstance(gains, dict) else None
    try:
        u_i = float(np.broadcast_to(np.asarray(u, dtype=float), (run.dof,))[i])
    except (TypeError, ValueError):
        u_i = math.nan
    return FILTER_LAGS / u_i if u_i > 0 else 0.02 * run.duration


def _filter_scale(runs: list[Run], i: int, unit: str) -> tuple[float, str]:
    """The half-height of joint i's filter panel, and a note on a peak of xi beyond it."""
    scale, peak, when = 0.0, 0.0, 0.0
    for run in runs:
        edot = run.qd_des[:, i] - run.v[:, i]
        after = run.t >= run.t[0] + _lag(run, i)
        scale = max(scale, _peak(edot), _peak(run.xi[after, i]))
        xi = np.abs(np.nan_to_num(run.xi[:, i], nan=0.0))
        k = int(np.argmax(xi))
        if xi[k] > peak:
            peak, when = float(xi[k]), float(run.t[k])
    scale = 1.1 * scale if scale > 0 else 1.0
    if peak <= scale:
        return scale, ""
    return scale, rf"$|\xi_{{{i + 1}}}|$ peaks at {peak:.3g} {unit} at t = {when:.3g} s (off scale)"


def _filter_figure(runs: list[Run], labels: list[str], colors: list[str]):  # type: ignore[no-untyped-def]
    units = [f"{u}/s" for u in joint_units(runs[0])]
    recorded = [bool(np.isfinite(r.v).any() and np.isfinite(r.qd_des).any()) for r in runs]
    fig, groups = _panels(runs[0].dof)
    for i, (ax,) in enumerate(groups):
        for k, (run, c, ok) in enumerate(zip(runs, colors, recorded)):
            ax.plot(run.t, run.xi[:, i], color=c, lw=_lw(k, len(runs), 2.0), alpha=0.7,
                    **_marks(run))
            if ok:  # dashed, on top: visible where xi follows the velocity error closely
                ax.plot(run.t, run.qd_des[:, i] - run.v[:, i], color="k" if len(runs) == 1 else c,
                        ls="--", lw=1.0, zorder=3, **_marks(run))
        notes = [] if all(recorded) else ["the velocity error is not recorded in " + ", ".join(
            _text(lab) for lab, ok in zip(labels, recorded) if not ok)]
        if any(recorded):
            scale, peak = _filter_scale([r for r, ok in zip(runs, recorded) if ok], i, units[i])
            ax.set_ylim(-scale, scale)
            notes = [peak] * bool(peak) + notes
        ax.set_ylabel(rf"$\xi_{{{i + 1}}}$, $\dot e_{{{i + 1}}}$ [{units[i]}]")
        ax.set_title(": ".join([_text(runs[0].joint_names[i]), *notes]), loc="left",
                     fontsize=PANEL_TITLE_SIZE)
    handles = _run_handles(labels, colors) + [
        _line(r"$\xi$, filter output (solid)", color="0.4", lw=2.0, alpha=0.7),
        _line(r"$\dot e = \dot q_d - \dot q$, true velocity error (dashed, on top)",
              color="k", ls="--", lw=1.0),
    ]
    _finish(fig, f"{_robot(runs)}: filter output $\\xi$ against the velocity error", handles)
    return fig
