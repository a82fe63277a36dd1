"""Counterparts of the paper's Figs. 1-5 (matplotlib, written atomically as PNG).

Angles in the figures are in degrees and torques in N.m, as in the paper.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._plotting import pyplot, save_figure
from ..control.saturation import get_saturation
from ..sim.run import Run
from .study import FIG2_ERROR_GAINS, LABELS, Study

COLORS = {"liu_zhu": "tab:blue", "msc": "tab:green", "loria_ortega": "tab:red"}
DPI = 130  # [dots per inch] of the PNG figures


def fig1(path: Path) -> Path:
    """Fig. 1: arctan(sigma x) for sigma = 1, 3, 10, and tanh x."""
    plt = pyplot()
    x = np.linspace(-3, 3, 1201)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    atan, tanh = get_saturation("atan"), get_saturation("tanh")
    for s, ls in ((1.0, "-"), (3.0, "--"), (10.0, "-.")):
        ax.plot(x, atan(x, np.full_like(x, s)), ls, label=f"arctan({s:g} x)")
    ax.plot(x, tanh(x, np.ones_like(x)), ":", color="k", label="tanh(x)")
    for p in (np.pi / 2, 1.0):
        ax.axhline(p, color="0.7", lw=0.6)
        ax.axhline(-p, color="0.7", lw=0.6)
    ax.set_xlabel("x")
    ax.set_ylabel("sat(x, sigma)")
    ax.set_title("Fig. 1  Saturation functions: arctan(sigma x) (p = pi/2) and tanh x (p = 1)")
    ax.legend()
    ax.grid(alpha=0.3)
    return save_figure(fig, path, DPI)


def _two_joint_plot(title: str, ylabel: str):  # type: ignore[no-untyped-def]
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(7.2, 6.4), sharex=True)
    fig.suptitle(title)
    for ax, tag in zip(axes, ("(a) 1st joint", "(b) 2nd joint")):
        ax.set_ylabel(f"{tag}\n{ylabel}")
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("t [s]")
    return fig, axes


def fig2(fig2_runs: dict[tuple[float, float], Run], path: Path) -> Path:
    """Fig. 2: liu_zhu's tracking errors for K_e = K_xi = diag{2,1}, diag{3,2}, diag{5,1.5}."""
    fig, axes = _two_joint_plot(
        "Fig. 2  Tracking errors for three error-gain matrices (K_e = K_xi)", "e [deg]"
    )
    for eg in FIG2_ERROR_GAINS:
        run = fig2_runs[eg]
        for j, ax in enumerate(axes):
            ax.plot(run.t, np.rad2deg(run.e[:, j]), lw=1.1, label=f"diag{{{eg[0]:g}, {eg[1]:g}}}")
    for ax in axes:
        ax.legend(title="K_e = K_xi")
    return save_figure(fig, path, DPI)


def fig3(run: Run, path: Path) -> Path:
    """Fig. 3: trajectory tracking of the proposed controller, q and q_d per joint."""
    fig, axes = _two_joint_plot(
        "Fig. 3  Trajectory tracking, proposed controller (K_e = K_xi = diag{3, 2})", "angle [deg]"
    )
    for j, ax in enumerate(axes):
        ax.plot(run.t, np.rad2deg(run.q_des[:, j]), "k--", lw=1.2, label="desired q_d")
        ax.plot(run.t, np.rad2deg(run.q[:, j]), color=COLORS["liu_zhu"], lw=1.1, label="actual q")
        ax.legend()
    return save_figure(fig, path, DPI)


def fig4(runs: dict[str, Run], path: Path) -> Path:
    """Fig. 4: tracking errors of the three controllers."""
    fig, axes = _two_joint_plot("Fig. 4  Comparison of tracking errors", "e [deg]")
    for name, run in runs.items():
        for j, ax in enumerate(axes):
            ax.plot(
                run.t,
                np.rad2deg(run.e[:, j]),
                color=COLORS.get(name),
                lw=1.0,
                label=LABELS.get(name, name),
            )
    for ax in axes:
        ax.legend()
    return save_figure(fig, path, DPI)


def fig5(runs: dict[str, Run], path: Path, effort_limit: np.ndarray) -> Path:
    """Fig. 5: torque inputs of the three controllers, with the limits +-tau_iM.

    The right column zooms into the first 50 ms, where L-O's transient is.
    """
    plt = pyplot()
    fig, axes = plt.subplots(
        2, 2, figsize=(10.5, 6.4), sharex="col", gridspec_kw={"width_ratios": [2.2, 1]}
    )
    fig.suptitle("Fig. 5  Comparison of torque inputs (right: the first 50 ms)")
    for j in range(2):
        lim = float(effort_limit[j])
        for k, ax in enumerate(axes[j]):
            for name, run in runs.items():
                sel = slice(None) if k == 0 else run.t <= 0.05
                ax.plot(
                    run.t[sel],
                    run.tau[sel, j],
                    color=COLORS.get(name),
                    lw=1.0,
                    label=LABELS.get(name, name),
                )
            ax.axhline(lim, color="k", ls=":", lw=1.0, label=f"+-tau_{j + 1}M = {lim:g} N.m")
            ax.axhline(-lim, color="k", ls=":", lw=1.0)
            ax.grid(alpha=0.3)
        axes[j][0].set_ylabel(f"({'ab'[j]}) {('1st', '2nd')[j]} joint\ntau [N.m]")
        axes[j][1].legend(loc="upper right", fontsize=7)
    axes[1][0].set_xlabel("t [s]")
    axes[1][1].set_xlabel("t [s]")
    return save_figure(fig, path, DPI)


def write_figures(study: Study, out_dir: str | os.PathLike[str]) -> list[Path]:
    """fig1.png ... fig5.png of the study into ``out_dir``."""
    out = Path(out_dir)
    limit = np.array(study.runs["liu_zhu"].metadata["effort_limit"], dtype=float)
    return [
        fig1(out / "fig1.png"),
        fig2(study.fig2_runs, out / "fig2.png"),
        fig3(study.runs["liu_zhu"], out / "fig3.png"),
        fig4(study.runs, out / "fig4.png"),
        fig5(study.runs, out / "fig5.png", limit),
    ]
