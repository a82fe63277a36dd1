"""A finished sweep's summary (summary.md) and plots (PNG), all written atomically.

- **Best certified settings.** A setting is a grid point (its gains, controller and other grid
  values); its score is the mean over its random samples of RMS ||e|| (Eq. (42)), its worst case
  the largest. Settings every sample of which is certified (Eq. (16)) and ran to the end are
  ranked; when none is, the best uncertified ones are listed under their own heading.
- **Torque limits without saturation.** With ``clip = false`` the commanded torque is applied
  as is, so ``limit_hit`` counts the members whose torque would have been cut by the actuator.
- **Sensitivity.** For every perturbation that varies (a random draw or a grid axis other than
  the controller and the gains): per controller, Spearman's rank correlation of the input x (and
  of |x|) with RMS ||e|| and of x with max_i peak |tau_i| / tau_iM, and the mean RMS ||e|| in the
  lower, middle and upper third of x (grid axes: at each level), which shows a harm that grows
  with the error's size in either direction.
- **Plots.** ``heatmap_rms.png``: mean RMS ||e|| over two numeric grid axes (the extended Fig. 2),
  one panel per controller, uncertified cells hatched. ``dist_rms.png`` and
  ``dist_peak_torque.png``: the distributions of RMS ||e|| and of each joint's peak |tau_i|
  (with tau_iM) over the members, per controller, when the sweep draws model errors or noise.

Angles are reported in degrees (the paper's unit), torques in N.m.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._io import atomic_path, write_text_atomic
from .spec import GAINS, PARAMETERS, MemberFactory

if TYPE_CHECKING:  # pragma: no cover
    from .runner import SweepResult

DEG = 180.0 / np.pi


def _plt():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:  # type: ignore[no-untyped-def]
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
    _plt().close(fig)
    return path


def perturbation_inputs(result: SweepResult, factory: MemberFactory) -> list[tuple[str, str]]:
    """(column, kind) of every varied perturbation input; kind is "random" or "grid"."""
    out: list[tuple[str, str]] = []
    skip = ("controller",) + GAINS + tuple(f"{g}_scale" for g in GAINS)
    for a in result.spec.axes:
        if a.param in skip:
            continue
        kind = "random" if a.is_random else "grid"
        p = PARAMETERS[a.param]
        if a.component is None and p.kind in ("joint", "link"):
            if a.is_random:
                names = factory.names_for(a.param)
                out += [(f"{a.param}.{n}", kind) for n in names]
            elif a.name in result.table.columns:
                out.append((a.name, kind))
        else:
            out.append((a.name, kind))
    return [(c, k) for c, k in out if c in result.table.columns]


def _settings(result: SweepResult):  # type: ignore[no-untyped-def]
    """One row per grid point: its varied values, certification, RMS and torque figures."""
    t = result.table
    cols = [a.name for a in result.spec.grid if a.name in t.columns]
    g = t.groupby("grid_index", sort=True)
    frame = g.agg(
        n=("member", "size"),
        ok=("ok", "all"),
        certified=("certified", "all"),
        rms_mean=("rms_norm", "mean"),
        rms_worst=("rms_norm", "max"),
        peak_ratio=("peak_ratio", "max"),
        limit_rate=("limit_hit", "mean"),
    )
    if cols:
        frame = frame.join(g[cols].first())
    frame["rms_mean"] *= DEG
    frame["rms_worst"] *= DEG
    return frame, cols


def _fmt(x: object, digits: int = 4) -> str:
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, float | np.floating):
        return "—" if not np.isfinite(x) else f"{x:.{digits}g}"
    return str(x)


def _md_table(head: list[str], rows: list[list[object]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_fmt(x) for x in r) + " |" for r in rows]
    return out


def _spearman(x, y) -> float:  # type: ignore[no-untyped-def]
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return float("nan")
    import pandas as pd

    rx = pd.Series(x[ok]).rank().to_numpy()
    ry = pd.Series(y[ok]).rank().to_numpy()
    return float(np.corrcoef(rx, ry)[0, 1])


def sensitivity(result: SweepResult, factory: MemberFactory) -> list[dict[str, object]]:
    """Per varied perturbation input and controller: rank correlations and RMS by level.

    ``levels`` holds the mean RMS ||e|| [deg] of the input's lower, middle and upper third of
    members (random inputs) or of each grid level; ``rho_abs`` is the rank correlation with |x|
    (a perturbation whose harm grows with its size either way shows there, not in ``rho_rms``).
    """
    t = result.table
    rows: list[dict[str, object]] = []
    ok = t[t["ok"]]
    for col, kind in perturbation_inputs(result, factory):
        for ctrl, sub in ok.groupby("controller", sort=False):
            x = sub[col].to_numpy(dtype=float)
            rms = sub["rms_norm"].to_numpy(dtype=float) * DEG
            ratio = sub["peak_ratio"].to_numpy(dtype=float)
            if len(x) < 2 or np.ptp(x) == 0:
                continue
            if kind == "random":
                order = np.argsort(x, kind="stable")
                parts = np.array_split(order, min(3, len(x)))
                levels = [float(np.mean(rms[part])) for part in parts]
            else:
                means = sub.groupby(col)["rms_norm"].mean() * DEG
                levels = [float(v) for v in means.to_numpy()]
            spans_zero = x.min() < 0 < x.max()
            rows.append(
                dict(
                    input=col,
                    kind=kind,
                    controller=ctrl,
                    n=len(x),
                    lo=float(x.min()),
                    hi=float(x.max()),
                    rho_rms=_spearman(x, rms),
                    rho_abs=_spearman(np.abs(x), rms) if spans_zero else float("nan"),
                    rho_torque=_spearman(x, ratio),
                    levels=levels,
                )
            )
    return rows


def summary_markdown(result: SweepResult, factory: MemberFactory) -> str:
    """The text of summary.md."""
    spec, t = result.spec, result.table
    setup = spec.setup
    ctx_robot = Path(setup.robot).name if "/" in setup.robot else setup.robot
    lines = [f"# Sweep `{spec.name}`", ""]
    sim = (
        "continuous time"
        if setup.simulation == "continuous"
        else "sampled-data control (zero-order hold; rate per member)"
    )
    n_fail = int((~t["ok"]).sum())
    lines += [
        f"{len(t)} members ({spec.grid_size} grid point(s) x {spec.samples} sample(s)) on "
        f"`{ctx_robot}`, trajectory `{setup.trajectory['type']}`, T = {setup.duration:g} s, "
        f"{sim}; model errors in the {setup.model_error}; torque clipping "
        f"{'on' if setup.clip else 'off'}; adjusting band {setup.band * DEG:.3g} deg. "
        f"{n_fail} run(s) failed.",
        "",
    ]
    if spec.axes:
        lines.append("Varied:")
        for a in spec.grid:
            lines.append(f"- `{a.name}` (grid): {', '.join(_fmt(v) for v in a.values)}")
        for a in spec.random:
            args = ", ".join(_fmt(v) for v in a.args)
            lines.append(f"- `{a.name}` (random): {a.law}({args})")
        lines.append("")
    if n_fail:
        msgs = t.loc[~t["ok"], "message"].value_counts().head(3)
        lines += ["Failures (most frequent):"] + [f"- {n} x {m}" for m, n in msgs.items()] + [""]

    settings, cols = _settings(result)
    cert = settings[settings["certified"] & settings["ok"]].sort_values("rms_mean")
    head = cols + [
        "certified",
        "mean RMS ‖e‖ [deg]",
        "worst RMS ‖e‖ [deg]",
        "max peak/τ_M",
        "limit hit",
    ]

    def rows_of(frame) -> list[list[object]]:  # type: ignore[no-untyped-def]
        return [
            [r[c] for c in cols]
            + [
                bool(r["certified"]),
                r["rms_mean"],
                r["rms_worst"],
                r["peak_ratio"],
                f"{100 * r['limit_rate']:.0f} %",
            ]
            for _, r in frame.head(spec.best).iterrows()
        ]

    lines += ["## Best certified settings", ""]
    if len(cert):
        lines += [
            f"{len(cert)} of {len(settings)} setting(s) certified by Eq. (16) for every sample; "
            f"the best {min(spec.best, len(cert))} by mean RMS ‖e‖ over "
            f"{spec.samples} sample(s):",
            "",
        ]
        lines += _md_table(head, rows_of(cert))
    else:
        lines += ["No setting is certified by Eq. (16) for all its samples."]
    uncert = settings[~settings["certified"] & settings["ok"]].sort_values("rms_mean")
    if len(uncert):
        lines += ["", "Best settings that are not certified (for comparison):", ""]
        lines += _md_table(head, rows_of(uncert))
    lines.append("")

    lines += ["## Torque limits without saturation", ""]
    clip_note = (
        "Torques were clipped at τ_M (`clip = true`): a hit means the clip was active."
        if setup.clip
        else "The commanded torque was applied unclipped: a hit is a violation of τ_M that a real "
        "actuator would have cut off."
    )
    lines += [clip_note, ""]
    joints = factory.joints
    head = (
        ["controller", "members", "limit hit"]
        + [f"{j} hit" for j in joints]
        + ["max peak/τ_M", "mean time at limit [s]"]
    )
    rows = []
    for ctrl, sub in t.groupby("controller", sort=False):
        tau = sub[[f"peak_tau.{j}" for j in joints]].to_numpy(dtype=float)
        lim = np.asarray(result.effort_limit, dtype=float)
        per_joint = [f"{100 * np.mean(tau[:, i] >= lim[i]):.0f} %" for i in range(len(joints))]
        rows.append(
            [ctrl, len(sub), f"{100 * sub['limit_hit'].mean():.0f} %"]
            + per_joint
            + [sub["peak_ratio"].max(), sub["limit_time"].mean()]
        )
    lines += _md_table(head, rows) + [""]

    sens = sensitivity(result, factory)
    lines += ["## Sensitivity to each perturbation", ""]
    if sens:
        lines += [
            "Spearman's ρ of the input x (and of |x|, for inputs on both sides of 0) with RMS ‖e‖ "
            "and of x with max peak/τ_M; mean RMS ‖e‖ [deg] of the members in the lower, middle "
            "and upper third of x (random inputs) or at each level (grid axes).",
            "",
        ]
        head = [
            "input",
            "controller",
            "range",
            "ρ(x, RMS)",
            "ρ(\\|x\\|, RMS)",
            "ρ(x, peak/τ_M)",
            "mean RMS ‖e‖ by level [deg]",
        ]
        lines += _md_table(
            head,
            [
                [
                    f"`{r['input']}` ({r['kind']})",
                    r["controller"],
                    f"{_fmt(r['lo'], 3)} … {_fmt(r['hi'], 3)}",
                    r["rho_rms"],
                    r["rho_abs"],
                    r["rho_torque"],
                    " / ".join(f"{v:.3g}" for v in r["levels"]),  # type: ignore[attr-defined]
                ]
                for r in sens
            ],
        )
    else:
        lines += ["No perturbation varies in this sweep."]
    lines += ["", "Units: angles in degrees, torques in N.m; results.parquet holds radians (SI)."]
    return "\n".join(lines) + "\n"


def heatmap_axes(result: SweepResult) -> tuple[str, str] | None:
    """The two grid axes of the RMS heatmap: [report] heatmap, else the first two numeric ones."""
    spec = result.spec
    if spec.heatmap is not None:
        return spec.heatmap
    numeric = [
        a.name
        for a in spec.grid
        if a.param != "controller"
        and all(isinstance(v, int | float) for v in a.values)
        and len(a.values) > 1
        and a.name in result.table.columns
    ]
    return (numeric[0], numeric[1]) if len(numeric) >= 2 else None


def plot_heatmap(result: SweepResult, path: Path) -> Path | None:
    """Mean RMS ||e|| [deg] over two grid axes, one panel per controller."""
    axes_xy = heatmap_axes(result)
    if axes_xy is None:
        return None
    xcol, ycol = axes_xy
    t = result.table
    plt = _plt()
    ctrls = list(dict.fromkeys(t["controller"]))
    fig, axs = plt.subplots(1, len(ctrls), figsize=(4.8 * len(ctrls) + 0.8, 4.2), squeeze=False)
    xs = np.sort(t[xcol].unique())
    ys = np.sort(t[ycol].unique())
    vmin = float(np.nanmin(t["rms_norm"])) * DEG
    vmax = float(np.nanmax(t["rms_norm"])) * DEG
    im = None
    for ax, ctrl in zip(axs[0], ctrls):
        sub = t[t["controller"] == ctrl]
        grid = np.full((len(ys), len(xs)), np.nan)
        cert = np.zeros_like(grid, dtype=bool)
        for (xv, yv), g in sub.groupby([xcol, ycol]):
            i, j = int(np.searchsorted(ys, yv)), int(np.searchsorted(xs, xv))
            grid[i, j] = float(g["rms_norm"].mean()) * DEG
            cert[i, j] = bool(g["certified"].all())
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis_r", vmin=vmin, vmax=vmax)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if np.isfinite(grid[i, j]):
                    ax.text(
                        j,
                        i,
                        f"{grid[i, j]:.2f}",
                        ha="center",
                        va="center",
                        fontsize=7,
                        color="w" if grid[i, j] > (vmin + vmax) / 2 else "k",
                    )
                if not cert[i, j]:
                    ax.add_patch(
                        plt.Rectangle(
                            (j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///", edgecolor="0.3", lw=0
                        )
                    )
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
        ax.set_xlabel(xcol)
        ax.set_ylabel(ycol)
        ax.set_title(ctrl)
    fig.colorbar(im, ax=axs[0].tolist(), label="RMS ‖e‖ [deg]")
    n = result.spec.samples
    fig.suptitle(
        f"{result.spec.name}: RMS of ‖e‖ over {xcol} and {ycol}"
        + (f" (mean of {n} samples)" if n > 1 else "")
        + "; hatched: not certified"
    )
    return _save(fig, path)


def _groups(t):  # type: ignore[no-untyped-def]
    return list(t.groupby("controller", sort=False))


def plot_distributions(result: SweepResult, factory: MemberFactory, out: Path) -> list[Path]:
    """Histograms of RMS ||e|| and of each joint's peak |tau_i| per controller."""
    spec, t = result.spec, result.table
    if spec.samples < 2 and not spec.random:
        return []
    t = t[t["ok"]]
    plt = _plt()
    files = []
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    for ctrl, sub in _groups(t):
        ax.hist(
            sub["rms_norm"] * DEG,
            bins=20,
            histtype="step",
            lw=1.6,
            label=f"{ctrl} (median {np.median(sub['rms_norm']) * DEG:.3g} deg)",
        )
    ax.set_xlabel("RMS ‖e‖ [deg]")
    ax.set_ylabel("members")
    ax.set_title(f"{spec.name}: RMS of the tracking error under model error")
    ax.legend()
    ax.grid(alpha=0.3)
    files.append(_save(fig, out / "dist_rms.png"))

    joints = factory.joints
    cols = min(3, len(joints))
    rows = int(np.ceil(len(joints) / cols))
    fig, axs = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    lim = np.asarray(result.effort_limit, dtype=float)
    for i, j in enumerate(joints):
        ax = axs[i // cols][i % cols]
        for ctrl, sub in _groups(t):
            ax.hist(sub[f"peak_tau.{j}"], bins=20, histtype="step", lw=1.4, label=ctrl)
        ax.axvline(lim[i], color="k", ls="--", lw=1.0, label="τ_M")
        ax.set_xlabel(f"peak |τ| {j} [N.m]")
        ax.set_ylabel("members")
        ax.grid(alpha=0.3)
    for k in range(len(joints), rows * cols):
        axs[k // cols][k % cols].axis("off")
    axs[0][0].legend(fontsize=8)
    fig.suptitle(f"{spec.name}: peak torque per joint under model error (τ_M dashed)")
    fig.tight_layout()
    files.append(_save(fig, out / "dist_peak_torque.png"))
    return files


def write_report(result: SweepResult, factory: MemberFactory) -> list[Path]:
    """Write summary.md and the plots into the sweep's folder; return the paths."""
    out = result.out
    files = [write_text_atomic(out / "summary.md", summary_markdown(result, factory))]
    heat = plot_heatmap(result, out / "heatmap_rms.png")
    if heat is not None:
        files.append(heat)
    files += plot_distributions(result, factory, out)
    return files
