"""A finished sweep's summary (summary.md) and plots (PNG), all written atomically.

- **Best certified settings.** A setting is a grid point (its gains, controller and other grid
  values); its score is the mean over its random samples of RMS ||e|| (Eq. (42)), its worst case
  the largest. Settings every sample of which is certified (Eq. (16)) and ran to the end are
  ranked; when none is, the best uncertified ones are listed under their own heading.
- **Torque limits without saturation.** With ``clip = false`` the commanded torque is applied
  as is, so ``limit_hit`` counts the members whose torque would have been cut by the actuator.
- **Sensitivity.** For every perturbation that varies (a random draw or a grid axis other than
  the controller and the gains), per controller and stratified by setting (:func:`sensitivity`):
  Spearman's rank correlation of the input x (and of |x|) with RMS ||e|| and of x with
  max_i peak |tau_i| / tau_iM, and the mean RMS ||e|| at each value of x or in the lower, middle
  and upper third of x, which shows a harm that grows with the error's size in either
  direction.
- **Plots.** ``heatmap_rms.png``: mean RMS ||e|| over two numeric grid axes (the extended Fig. 2),
  one panel per controller, uncertified cells hatched; grouped bars instead when neither axis
  has three values. ``dist_rms.png`` and ``dist_peak_torque.png``: box plots (each member a dot,
  boxes coloured by controller) of RMS ||e|| and of each joint's peak |tau_i| (with tau_iM; up
  to three columns of joints) over the random draws of each setting, when the sweep draws model
  errors or noise. Axes are labelled with the parameters' symbols and units
  (:func:`parameter_label`: ``kp.joint1`` is $K_{p,1}$ [N.m], [N] on a prismatic joint, whose
  positions are in m: ``ke.<joint>`` [1/m], ``q0.<joint>`` [m]). On a sweep of the paper's arm
  and trajectory, the heatmap marks the paper's own settings in its plane
  (:func:`paper_points`): Table 2's K_e = K_xi = diag{3, 2} and Fig. 2's other two.

Angles are reported in degrees (the paper's unit), torques in N.m (forces in N).
"""

from __future__ import annotations

import warnings
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pandas.api.types import is_numeric_dtype

from .._io import write_text_atomic
from .._plotting import pyplot, save_figure
from ..analysis.metrics import PRISMATIC_BAND
from ..paper import study as paper
from ..plots.run import wrap_to_width
from .evaluate import context
from .result import SweepResult
from .spec import GAINS, PARAMETERS, MemberFactory

DEG = 180.0 / np.pi
DPI = 120  # [dots per inch] of the PNG plots


def perturbation_inputs(result: SweepResult, factory: MemberFactory) -> list[tuple[str, str]]:
    """(column, kind) of every varied numeric perturbation input; kind is "grid", "choice" (a
    random pick among values) or "random" (a continuous draw)."""
    out: list[tuple[str, str]] = []
    skip = ("controller",) + GAINS + tuple(f"{g}_scale" for g in GAINS)
    for a in result.spec.axes:
        if a.param in skip:
            continue
        kind = "grid" if not a.is_random else "choice" if a.law == "choice" else "random"
        p = PARAMETERS[a.param]
        if a.component is None and p.kind in ("joint", "link"):
            if a.is_random:
                names = factory.names_for(a.param)
                out += [(f"{a.param}.{n}", kind) for n in names]
            elif a.name in result.table.columns:
                out.append((a.name, kind))
        else:
            out.append((a.name, kind))
    t = result.table
    # pandas' own test: a column of per-joint vectors is text, whose StringDtype numpy cannot read
    return [(c, k) for c, k in out if c in t.columns and is_numeric_dtype(t[c])]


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
    scale = rms_unit(result)[0]
    frame["rms_mean"] *= scale
    frame["rms_worst"] *= scale
    return frame, cols


def _fmt(x: object, digits: int = 4) -> str:
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, float | np.floating):
        return "—" if not np.isfinite(x) else f"{x:.{digits}g}"
    return str(x)


def _value(x: float) -> str:
    """An input's value: whole numbers in full (4096 counts/rev, not 4.1e+03), others to three
    significant digits."""
    if np.isfinite(x) and float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return _fmt(float(x), 3)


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

    Stratified by setting: the statistics are taken within each setting (a grid point of the
    other grid axes: gains, ...), so a perturbation is judged with everything else held, then
    combined over the controller's settings. ``rho_rms`` (``rho_abs``, ``rho_torque``) is the
    median over settings of Spearman's rank correlation of x (of |x|, for inputs on both sides of
    0) with RMS ||e|| (of x with max_i peak |tau_i| / tau_iM). ``levels`` is the mean RMS ||e||
    (:func:`rms_unit`) at each value of a grid axis or a random choice, else in the lower,
    middle and upper third of a setting's members, averaged over settings.
    """
    t = result.table
    rows: list[dict[str, object]] = []
    ok = t[t["ok"]]
    grid_cols = [a.name for a in result.spec.grid if a.name in t.columns]
    scale = rms_unit(result)[0]
    for col, kind in perturbation_inputs(result, factory):
        held = [c for c in grid_cols if c not in (col, "controller")]
        for ctrl, by_ctrl in ok.groupby("controller", sort=False):
            x_all = by_ctrl[col].to_numpy(dtype=float)
            values = np.unique(x_all)
            if values.size < 2:
                continue
            discrete = kind != "random"
            stats = []
            for _, sub in by_ctrl.groupby(held, sort=False) if held else [((), by_ctrl)]:
                x = sub[col].to_numpy(dtype=float)
                rms = sub["rms_norm"].to_numpy(dtype=float) * scale
                ratio = sub["peak_ratio"].to_numpy(dtype=float)
                if len(x) < 2 or np.ptp(x) == 0:
                    continue
                if discrete:
                    lv = [float(np.mean(rms[x == v])) if np.any(x == v) else np.nan for v in values]
                else:
                    parts = np.array_split(np.argsort(x, kind="stable"), min(3, len(x)))
                    lv = [float(np.mean(rms[p])) for p in parts] + [np.nan] * (3 - len(parts))
                spans_zero = x.min() < 0 < x.max()
                stats.append(
                    (
                        _spearman(x, rms),
                        _spearman(np.abs(x), rms) if spans_zero else np.nan,
                        _spearman(x, ratio),
                        lv,
                    )
                )
            if not stats:
                continue
            rho = np.array([s[:3] for s in stats], dtype=float)
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                med = np.nanmedian(rho, axis=0) if rho.size else [np.nan] * 3
                levels = np.nanmean(np.array([s[3] for s in stats], dtype=float), axis=0)
            rows.append(
                dict(
                    input=col,
                    kind=kind,
                    controller=ctrl,
                    settings=len(stats),
                    n=len(by_ctrl),
                    lo=float(x_all.min()),
                    hi=float(x_all.max()),
                    rho_rms=float(med[0]),
                    rho_abs=float(med[1]),
                    rho_torque=float(med[2]),
                    levels=[float(v) for v in levels],
                    how="per value (" + ", ".join(_value(float(v)) for v in values) + ")"
                    if discrete
                    else "thirds",
                )
            )
    return rows


def _band_text(result: SweepResult) -> str:
    """The adjusting-time bands of the summary: ``[setup] band`` in deg on revolute joints,
    0.1 mm on prismatic ones (:func:`~boundtrack.sweep.evaluate.joint_bands`)."""
    rotary = f"{result.spec.setup.band * DEG:.3g} deg"
    prismatic = prismatic_joints(result)
    joints = context(result.spec).robot.joint_names
    linear = f"{PRISMATIC_BAND * 1e3:g} mm"
    if not prismatic:
        return rotary
    if len(prismatic) == len(joints):
        return linear
    return f"{rotary}, {linear} on {', '.join(j for j in joints if j in prismatic)}"


def summary_markdown(result: SweepResult, factory: MemberFactory) -> str:
    """The text of summary.md."""
    lines = _md_setting(result)
    lines += _md_best(result)
    lines += _md_limits(result, factory)
    lines += _md_sensitivity(result, factory)
    if not result.table["ok"].any():
        lines += ["", "No member ran to the end, so no figure was drawn: see the failures "
                      "above."]
    units = {"deg": "Units: angles in degrees, torques in N.m",
             "m": "Units: RMS ‖e‖ in m, forces in N (every joint is prismatic)",
             "rad, m": "Units: RMS ‖e‖ in rad and m (the arm has a prismatic joint), torques in "
                       "N.m, forces in N"}[rms_unit(result)[1]]
    lines += ["", units + "; results.parquet holds SI."]
    return "\n".join(lines) + "\n"


def _md_setting(result: SweepResult) -> list[str]:
    """summary.md's title, the setting, what varies and the most frequent failures."""
    spec, t = result.spec, result.table
    setup = spec.setup
    ctx_robot = Path(setup.robot).name if "/" in setup.robot else setup.robot
    lines = [f"# Sweep `{spec.name}`", ""]
    sim = (
        "continuous time"
        if setup.mode == "continuous"
        else "sampled-data control (zero-order hold; rate per member)"
    )
    n_fail = int((~t["ok"]).sum())
    lines += [
        f"{len(t)} members ({spec.grid_size} grid point(s) x {spec.samples} sample(s)) on "
        f"`{ctx_robot}`, trajectory `{setup.trajectory['type']}`, T = {setup.duration:g} s, "
        f"{sim}; model errors in the {setup.model_error}; torque clipping "
        f"{'on' if setup.clip else 'off'}; adjusting band {_band_text(result)}. "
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
    return lines


def _md_best(result: SweepResult) -> list[str]:
    """summary.md's best certified settings (and the best uncertified ones beside them)."""
    spec = result.spec
    lines: list[str] = []
    settings, cols = _settings(result)
    cert = settings[settings["certified"] & settings["ok"]].sort_values("rms_mean")
    unit = rms_unit(result)[1]
    head = cols + [
        "certified",
        f"mean RMS ‖e‖ [{unit}]",
        f"worst RMS ‖e‖ [{unit}]",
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
    failing = int((~settings["ok"]).sum())
    if failing:
        lines += ["", f"{failing} of {len(settings)} setting(s) had a member that failed (see "
                  "Failures above) and are left out of these tables."]
    lines.append("")
    return lines


def _md_limits(result: SweepResult, factory: MemberFactory) -> list[str]:
    """summary.md's torque-limit table: how often each controller's torque reached tau_M."""
    setup, t = result.spec.setup, result.table
    lines: list[str] = []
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
    return lines


def _md_sensitivity(result: SweepResult, factory: MemberFactory) -> list[str]:
    """summary.md's sensitivity of RMS ||e|| and peak torque to each perturbation."""
    lines: list[str] = []
    sens = sensitivity(result, factory)
    lines += ["## Sensitivity to each perturbation", ""]
    if sens:
        lines += [
            "Within each setting (the other grid values held), then combined per controller: "
            "the median over settings of Spearman's ρ of the input x (and of |x|, for inputs on "
            "both sides of 0) with RMS ‖e‖ and of x with max peak/τ_M, and the mean RMS ‖e‖ at "
            "each value of x, or in the lower, middle and upper third of x.",
            "",
        ]
        head = [
            "input",
            "controller",
            "range",
            "ρ(x, RMS)",
            "ρ(\\|x\\|, RMS)",
            "ρ(x, peak/τ_M)",
            f"mean RMS ‖e‖ [{rms_unit(result)[1]}]",
            "levels",
        ]
        lines += _md_table(
            head,
            [
                [
                    f"`{r['input']}`",
                    r["controller"],
                    f"{_value(r['lo'])} … {_value(r['hi'])}",
                    r["rho_rms"],
                    r["rho_abs"],
                    r["rho_torque"],
                    " / ".join(f"{v:.3g}" if np.isfinite(v) else "—"  # a third with no member
                               for v in r["levels"]),  # type: ignore[attr-defined]
                    r["how"],
                ]
                for r in sens
            ],
        )
    else:
        lines += ["No perturbation varies in this sweep."]
    return lines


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


#: Parameter symbols of the plots' labels (mathtext): name -> (letter, subscript).
SYMBOLS = {"kp": ("K", "p"), "kd": ("K", "d"), "ke": ("K", "e"), "kxi": ("K", r"\xi"),
           "u": ("U", ""), "q0": ("q", "0"), "e0": ("e", "0")}
#: Words for the other parameters in the plots' labels.
WORDS = {"encoder_counts": "encoder", "noise": r"noise $\sigma$", "rate": "control rate",
         "mass_error": "mass error", "inertia_error": "inertia error",
         "friction_error": "$F_v$ error", "e0_scale": "factor on $e_0$"}


def _plain(text: str) -> str:
    """Text for a plot: a '$' in a joint or link name must not start mathtext."""
    return text.replace("$", r"\$")


def linear_unit(unit: str) -> str:
    """A revolute joint's unit as a prismatic joint has it: torques in N instead of N.m,
    positions in m instead of rad (``1/rad`` -> ``1/m``, ``s/rad`` -> ``s/m``)."""
    return unit.replace("N.m", "N").replace("rad", "m")


def _unit(p, part: str, joints: Sequence[str], prismatic: Collection[str]) -> str:  # type: ignore[no-untyped-def]
    """The unit of parameter ``p`` on joint ``part`` (or on every joint, for a parameter given
    once for all): its own on revolute joints, :func:`linear_unit` on prismatic ones."""
    linear = linear_unit(p.unit)
    if linear == p.unit or not prismatic:
        return p.unit
    if part:
        return linear if part in prismatic else p.unit
    named = [j for j in joints if j in prismatic]
    if joints and len(named) == len(joints):
        return linear
    return f"{p.unit}; {linear} on {', '.join(_plain(j) for j in named or sorted(prismatic))}"


def _symbol_and_unit(name: str, joints: Sequence[str], prismatic: Collection[str]
                     ) -> tuple[str, str]:
    """(symbol or words, unit) of a grid axis or perturbation column: ``kp.joint1`` ->
    (``$K_{p,1}$``, ``N.m``); the unit is "" for a dimensionless one."""
    param, _, part = name.partition(".")
    p = PARAMETERS.get(param)
    if p is None:
        return _plain(name), ""
    unit = _unit(p, part, joints, prismatic)
    if param in SYMBOLS:
        letter, sub = SYMBOLS[param]
        index = str(list(joints).index(part) + 1) if part in joints else ""
        subs = ",".join(s for s in (sub, index) if s)
        symbol = f"${letter}_{{{subs}}}$" if subs else f"${letter}$"
        named = f" ({_plain(part)})" if part and not index else ""
        return symbol + named, unit
    base = param.removesuffix("_scale")
    if param.endswith("_scale") and base in SYMBOLS:
        letter, sub = SYMBOLS[base]
        return (f"factor on ${letter}_{{{sub}}}$" if sub else f"factor on ${letter}$"), unit
    word = WORDS.get(param, param.replace("_", " "))
    return word + (f", {_plain(part)}" if part else ""), unit


def parameter_label(name: str, joints: Sequence[str] = (), prismatic: Collection[str] = ()) -> str:
    """A grid axis or perturbation column as a plot label with its unit: ``kp.joint1`` ->
    ``$K_{p,1}$ [N.m]`` (the joint's index in ``joints``; [N] when ``joint1`` is one of the
    ``prismatic`` joints, whose positions are in m), ``encoder_counts`` -> ``encoder
    [counts/rev]``, ``mass_error.link2`` -> ``mass error, link2 (relative)``."""
    symbol, unit = _symbol_and_unit(name, joints, prismatic)
    if unit:
        return f"{symbol} [{unit}]"
    return symbol + (" (relative)" if name.partition(".")[0].endswith("_error") else "")


def value_label(name: str, value: object, joints: Sequence[str] = (),
                prismatic: Collection[str] = ()) -> str:
    """A parameter's value as a plot reads it, named and with its unit: ``kp.joint1`` at 4.5 ->
    ``$K_{p,1}$ = 4.5 N.m``, ``encoder_counts`` at 4096 -> ``encoder = 4096 counts/rev``,
    ``mass_error.link2`` at 0.1 -> ``mass error, link2 = 0.1`` (relative); a unit that differs
    between joints stays in brackets (``$K_{p}$ = 4 [N.m; N on quill]``)."""
    symbol, unit = _symbol_and_unit(name, joints, prismatic)
    if isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool):
        x = float(value)
        text = str(int(x)) if x.is_integer() and abs(x) < 1e15 else f"{x:g}"
    else:
        text = _plain(str(value))
    if not unit:
        return f"{symbol} = {text}"
    return f"{symbol} = {text} " + (f"[{unit}]" if ";" in unit else unit)


def _joints(table) -> list[str]:  # type: ignore[no-untyped-def]
    """The arm's joints, in order, from the table's per-joint RMS columns."""
    return [c.removeprefix("rms.") for c in table.columns if c.startswith("rms.")]


def prismatic_joints(result: SweepResult) -> frozenset[str]:
    """The names of the sweep arm's prismatic joints (forces in N, positions in m), from the
    robot the sweep ran on (its process's context, built by the runner)."""
    robot = context(result.spec).robot
    return frozenset(j for j, rev in zip(robot.joint_names, robot.revolute) if not rev)


def rms_unit(result: SweepResult) -> tuple[float, str]:
    """(factor from SI, unit) of RMS ||e||: degrees on an arm of revolute joints (the paper's
    unit), SI on one with a prismatic joint (the norm then sums rad and m; m alone when every
    joint is prismatic)."""
    prismatic = prismatic_joints(result)
    if not prismatic:
        return DEG, "deg"
    return 1.0, "m" if len(prismatic) == len(context(result.spec).robot.joint_names) else "rad, m"


@dataclass(frozen=True)
class _Panel:
    """One controller's cells on the (y, x) grid: the mean RMS ||e|| of the members that ran
    to the end (times the unit's scale from SI; NaN where none did), whether Eq. (16) certifies
    every member, and how many of how many members failed."""

    name: str
    mean: np.ndarray
    certified: np.ndarray
    failed: np.ndarray
    members: np.ndarray

    def text(self, i: int, j: int) -> str:
        """Cell (i, j)'s words: its mean, with the members that failed when some did."""
        k, n = int(self.failed[i, j]), int(self.members[i, j])
        if not np.isfinite(self.mean[i, j]):
            return FAILED
        return _cell(float(self.mean[i, j])) + (f"\n{k}/{n} failed" if k else "")


def _heat_panels(t, xcol: str, ycol: str, xs, ys, scale: float = DEG  # type: ignore[no-untyped-def]
                 ) -> list[_Panel]:
    """Per controller, its cells (:class:`_Panel`)."""
    panels = []
    for ctrl in dict.fromkeys(t["controller"]):
        sub = t[t["controller"] == ctrl]
        grid = np.full((len(ys), len(xs)), np.nan)
        cert = np.zeros_like(grid, dtype=bool)
        failed, members = np.zeros(grid.shape, dtype=int), np.zeros(grid.shape, dtype=int)
        for (xv, yv), g in sub.groupby([xcol, ycol]):
            i, j = int(np.searchsorted(ys, yv)), int(np.searchsorted(xs, xv))
            ran = g[g["ok"]]
            if len(ran):
                grid[i, j] = float(ran["rms_norm"].mean()) * scale
            cert[i, j] = bool(g["certified"].all())
            failed[i, j], members[i, j] = int((~g["ok"]).sum()), len(g)
        panels.append(_Panel(str(ctrl), grid, cert, failed, members))
    return panels


def _cell(v: float) -> str:
    """A cell's number with three significant digits, trailing zeros kept (1.80, 21.0, 123)."""
    digits = 2 - int(np.floor(np.log10(abs(v)))) if v else 2
    return f"{v:.{max(0, digits)}f}"


def _ink(rgba) -> str:  # type: ignore[no-untyped-def]
    """Black or white, whichever reads on a cell of colour ``rgba`` (by its luminance)."""
    r, g, b = rgba[:3]
    return "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"


#: The word in a heatmap cell (or over a bar) none of whose members ran to the end.
FAILED = "all failed"

#: How the paper's own settings are drawn on a heatmap: (legend label, outline style).
PAPER_MARKS = {
    "table2": ("the paper's setting (Table 2, Figs. 3-5)", {"ls": "-", "lw": 2.6}),
    "fig2": ("the paper's other Fig. 2 error gains", {"ls": (0, (2.5, 1.5)), "lw": 1.8}),
}
PAPER_COLOR = "tab:red"


def _paper_value(col: str, joints: Sequence[str], error_gains: tuple[float, float]) -> float | None:
    """The paper's value of column ``col`` (``kp.<joint>``, ``ke``, ...) with these K_e = K_xi;
    None for a column the paper does not set, or sets differently on its two joints when the
    column holds one value for both."""
    param, _, part = col.partition(".")
    values = {"kp": paper.KP, "kd": paper.KD, "u": paper.U, "ke": error_gains,
              "kxi": error_gains}.get(param)
    if values is None or len(joints) != len(values):
        return None
    if part:
        return float(values[list(joints).index(part)]) if part in joints else None
    return float(values[0]) if len(set(values)) == 1 else None


def paper_points(result: SweepResult, xcol: str, ycol: str) -> list[tuple[float, float, str]]:
    """The paper's own settings in the plane of grid axes (``xcol``, ``ycol``): (x, y, kind),
    kind ``"table2"`` for the setting of Table 2 and Figs. 3-5 (K_p = diag{4.5, 4}, K_d =
    diag{1.5, 0.5}, U = diag{500, 500}, K_e = K_xi = diag{3, 2}) and ``"fig2"`` for Fig. 2's
    other error gains (diag{2, 1}, diag{5, 1.5}). Only for a sweep of the paper's arm and
    trajectory, and only on axes of the gains (K_p, K_d, U, K_e, K_xi)."""
    setup = result.spec.setup
    if Path(setup.robot).stem != "direct_drive_2dof" or setup.trajectory.get("type") != "paper":
        return []
    joints = _joints(result.table)
    points: dict[tuple[float, float], str] = {}
    for eg in paper.FIG2_ERROR_GAINS:
        x, y = _paper_value(xcol, joints, eg), _paper_value(ycol, joints, eg)
        if x is not None and y is not None:
            kind = "table2" if eg == paper.ERROR_GAINS else "fig2"
            points[(x, y)] = "table2" if points.get((x, y)) == "table2" else kind
    return [(x, y, kind) for (x, y), kind in points.items()]


def _cell_position(value: float, values: np.ndarray) -> float | None:
    """Where ``value`` lies on a heatmap axis of cells at the sorted ``values`` (cell index,
    interpolated between cells); None outside them."""
    if not values[0] <= value <= values[-1]:
        return None
    return float(np.interp(value, values, np.arange(len(values))))


def _mark_paper_points(fig, axs, points, xs, ys) -> None:  # type: ignore[no-untyped-def]
    """Outline the cells of the paper's settings on every panel (a marker between cells), with
    a legend below the panels."""
    plt = pyplot()
    drawn: dict[str, object] = {}
    for x, y, kind in points:
        j, i = _cell_position(x, xs), _cell_position(y, ys)
        if i is None or j is None:
            continue  # outside the swept range
        label, style = PAPER_MARKS[kind]
        for ax in axs:
            ax.add_patch(plt.Rectangle((j - 0.46, i - 0.46), 0.92, 0.92, fill=False,
                                       edgecolor=PAPER_COLOR, zorder=4, gid=f"paper:{kind}",
                                       **style))
        drawn[kind] = plt.Rectangle((0, 0), 1, 1, fill=False, edgecolor=PAPER_COLOR, label=label,
                                    **style)
    if drawn:
        handles = [drawn[k] for k in PAPER_MARKS if k in drawn]
        fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8,
                   frameon=False)


def _heat_grid(panels, xs, ys, labels: tuple[str, str], unit: str = "deg"):  # type: ignore[no-untyped-def]
    """One heatmap per controller, cells numbered, uncertified cells hatched."""
    plt = pyplot()
    values = np.concatenate([p.mean.ravel() for p in panels])
    norm = plt.Normalize(float(np.nanmin(values)), float(np.nanmax(values)))
    cmap = plt.get_cmap("viridis_r")
    size = 9 if len(xs) * len(ys) <= 42 else 7
    fig, axs = plt.subplots(1, len(panels), figsize=(0.75 * len(xs) * len(panels) + 3.2,
                            0.55 * len(ys) + 2.6), squeeze=False, sharey=True,
                            layout="constrained")
    im = None
    for ax, panel in zip(axs[0], panels):
        ctrl, grid, cert = panel.name, panel.mean, panel.certified
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap=cmap, norm=norm)
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                ax.text(j, i, panel.text(i, j), ha="center", va="center",
                        fontsize=size if not panel.failed[i, j] else size - 2,
                        color=_ink(cmap(norm(v))))
            else:  # no member of the cell ran to the end: no mean to colour
                ax.text(j, i, FAILED, ha="center", va="center", fontsize=size - 2, color="0.3")
            if not cert[i, j]:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                           edgecolor="0.3", lw=0))
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
        ax.set_xlabel(labels[0])
        ax.set_title(_plain(ctrl))
    axs[0][0].set_ylabel(labels[1])  # shared: once, so labels of panels never collide
    fig.colorbar(im, ax=axs[0].tolist(), label=rf"mean RMS $\|e\|$ [{unit}]")
    return fig


def _bar_panels(panels, xs, ys, labels: tuple[str, str], unit: str = "deg",  # type: ignore[no-untyped-def]
                names: Sequence[str] = ()):
    """Fewer than three values on each axis: grouped bars (x values, one bar per y value) per
    controller instead of a heatmap of a few cells; uncertified bars hatched. ``names``: the
    legend's name of each y value (:func:`value_label`), else ``label = value``."""
    plt = pyplot()
    fig, axs = plt.subplots(1, len(panels), figsize=(1.7 * len(xs) * len(panels) + 1.6, 3.8),
                            squeeze=False, sharey=True, layout="constrained")
    width = 0.8 / len(ys)
    colors = plt.get_cmap("viridis")(np.linspace(0.25, 0.8, len(ys)))
    for ax, panel in zip(axs[0], panels):
        ctrl, grid, cert = panel.name, panel.mean, panel.certified
        for i, y in enumerate(ys):
            pos = np.arange(len(xs)) + (i - (len(ys) - 1) / 2) * width
            bars = ax.bar(pos, np.nan_to_num(grid[i]), width * 0.95, color=colors[i],
                          label=names[i] if names else f"{labels[1]} = {y:g}")
            for j, (bar, ok, v) in enumerate(zip(bars, cert[i], grid[i])):
                if not ok:
                    bar.set_hatch("///")
                ax.annotate(panel.text(i, j),
                            (bar.get_x() + bar.get_width() / 2, v if np.isfinite(v) else 0.0),
                            xytext=(0, 2), textcoords="offset points", ha="center",
                            va="bottom", fontsize=8)
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_xlabel(labels[0])
        ax.set_title(_plain(ctrl))
        ax.grid(alpha=0.3, axis="y")
        ax.margins(y=0.12)
    axs[0][0].set_ylabel(rf"mean RMS $\|e\|$ [{unit}]")
    handles, names = axs[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncols=len(ys), fontsize=8,
               frameon=False)
    return fig


def plot_heatmap(result: SweepResult, path: Path) -> Path | None:
    """Mean RMS ||e|| [deg; rad, m with a prismatic joint] over two grid axes, one panel per
    controller.

    Each cell is the mean over the random draws (and any other grid axis) at that point; a
    hatched cell has a member that Eq. (16) does not certify. With fewer than three values on
    both axes the means are drawn as grouped bars instead.
    """
    axes_xy = heatmap_axes(result)
    if axes_xy is None:
        return None
    xcol, ycol = axes_xy
    t = result.table
    xs, ys = np.sort(t[xcol].unique()), np.sort(t[ycol].unique())
    scale, unit = rms_unit(result)
    panels = _heat_panels(t, xcol, ycol, xs, ys, scale)
    if not any(np.isfinite(p.mean).any() for p in panels):
        return None  # every member failed: nothing to colour (summary.md says so)
    joints, prismatic = _joints(t), prismatic_joints(result)
    labels = (parameter_label(xcol, joints, prismatic), parameter_label(ycol, joints, prismatic))
    small = len(xs) < 3 and len(ys) < 3
    if small:
        names = [value_label(ycol, y, joints, prismatic) for y in ys]
        fig = _bar_panels(panels, xs, ys, labels, unit=unit, names=names)
    else:
        fig = _heat_grid(panels, xs, ys, labels, unit=unit)
    if not small:
        _mark_paper_points(fig, fig.axes[: len(panels)], paper_points(result, xcol, ycol), xs, ys)
    others = [parameter_label(a.name, joints, prismatic) for a in result.spec.grid
              if a.name not in (xcol, ycol, "controller")]
    pooled = (["the random draws"] if result.spec.samples > 1 else []) + others
    title = (f"{_plain(result.spec.name)}: RMS of $\\|e\\|$ over {labels[0]} and {labels[1]}\n"
             + (f"mean over {', '.join(pooled)}; " if pooled else "")
             + "hatched: not certified by Eq. (16)"
             + ("; k/N failed: the mean of the members that ran to the end"
                if any(((p.failed > 0) & (p.failed < p.members)).any() for p in panels) else ""))
    fig.suptitle(wrap_to_width(fig, title, 10, fig.get_figwidth() - 0.3), fontsize=10)
    return save_figure(fig, path, DPI)


#: Most settings drawn as separate boxes; beyond, the members are grouped by controller.
MAX_BOXES = 24
COLORS = {"liu_zhu": "tab:blue", "msc": "tab:green", "loria_ortega": "tab:red"}


def _box_groups(result: SweepResult, t) -> tuple[list[tuple[str, str, object]], str, str]:  # type: ignore[no-untyped-def]
    """(label, controller, rows) per setting (grid point), or per controller when there are too
    many settings; the x-axis label saying what the boxes are; and a note of the grid values
    every setting shares ("" when none).

    A setting's label names each grid value that differs between settings with its parameter
    and unit, one per line under its controller (``$K_{p,1}$ = 4.5 N.m``); the values every
    setting shares are said once, in the note, and a controller common to all in the axis
    label."""
    import pandas as pd

    cols = [a.name for a in result.spec.grid if a.name in t.columns and a.name != "controller"]
    by_setting = list(t.groupby("grid_index", sort=True))
    if len(by_setting) > MAX_BOXES or not cols:
        groups = [(_plain(str(c)), str(c), sub) for c, sub in t.groupby("controller", sort=False)]
        pooled = len(by_setting) > 1 and cols
        return groups, "controller" + (f" (its {len(by_setting) // max(1, len(groups))} "
                                       "settings pooled)" if pooled else ""), ""
    joints, prismatic = _joints(t), prismatic_joints(result)
    firsts = [sub.iloc[0] for _, sub in by_setting]
    varies = [c for c in cols if pd.Series([f[c] for f in firsts]).nunique(dropna=False) > 1]
    ctrls = list(dict.fromkeys(str(f["controller"]) for f in firsts))
    out = []
    for (_, sub), first in zip(by_setting, firsts):
        lines = ([_plain(str(first["controller"]))] if len(ctrls) > 1 else []) + [
            value_label(c, first[c], joints, prismatic) for c in varies]
        out.append(("\n".join(lines) or _plain(ctrls[0]), str(first["controller"]), sub))
    held = [value_label(c, firsts[0][c], joints, prismatic) for c in cols if c not in varies]
    what = "setting (grid point)" + (f" of {_plain(ctrls[0])}" if len(ctrls) == 1 else "")
    return out, what, (f"every setting at {', '.join(held)}" if held else "")


#: [pt] of the distribution figures' titles.
TITLE_SIZE = 11
#: [pt] of the box plots' tick labels (the settings' names).
TICK_SIZE = 8
#: [in] widest distribution figure with horizontal tick labels; a wider one turns them upright.
MAX_WIDTH = 16.0


def _boxes(ax, groups, values) -> None:  # type: ignore[no-untyped-def]
    data = [np.asarray(values(sub), dtype=float) for _, _, sub in groups]
    parts = ax.boxplot(data, patch_artist=True, widths=0.6, showfliers=False,
                       medianprops={"color": "k"})
    for patch, (_, ctrl, _) in zip(parts["boxes"], groups):
        patch.set_facecolor(COLORS.get(ctrl, "tab:gray"))
        patch.set_alpha(0.35)
    rng = np.random.default_rng(0)  # fixed jitter: the same plot every run
    for k, d in enumerate(data, start=1):
        ax.plot(k + rng.uniform(-0.15, 0.15, d.size), d, ".", ms=3, color="0.2")
    ax.set_xticks(range(1, len(groups) + 1), [g[0] for g in groups], fontsize=TICK_SIZE)
    ax.grid(alpha=0.3, axis="y")


def _fit_ticks(fig, axs, n: int, ncols: int, height: float) -> None:  # type: ignore[no-untyped-def]
    """Size ``fig`` (``ncols`` columns of panels of ``n`` boxes, ``height`` [in] besides the
    tick labels) so that no two tick labels overlap: each box as wide as its widest label, or,
    when that would make the figure wider than :data:`MAX_WIDTH`, the labels turned upright and
    the figure taller by their length."""
    renderer = fig.canvas.get_renderer()
    boxes = [lab.get_window_extent(renderer) for lab in axs[-1].get_xticklabels()]
    wide = max((b.width for b in boxes), default=0.0) / fig.dpi  # [in]
    tall = max((b.height for b in boxes), default=0.0) / fig.dpi
    width, below = ncols * (n * max(0.6, wide + 0.2) + 1.2), tall
    if width > MAX_WIDTH:
        for ax in axs:
            ax.tick_params(axis="x", labelrotation=90)
        width, below = ncols * (n * max(0.45, tall + 0.15) + 1.2), wide
    fig.set_size_inches(max(6.0, width), height + below)


def _colour_legend(fig, groups) -> None:  # type: ignore[no-untyped-def]
    """What the box colours and the dots mean, below the panels."""
    plt = pyplot()
    ctrls = list(dict.fromkeys(ctrl for _, ctrl, _ in groups))
    handles = [plt.Rectangle((0, 0), 1, 1, facecolor=COLORS.get(c, "tab:gray"), alpha=0.35,
                             edgecolor="k", label=_plain(c)) for c in ctrls]
    handles.append(plt.Line2D([], [], ls="", marker=".", color="0.2", label="one member"))
    handles.append(plt.Line2D([], [], color="k", label="median; box: quartiles"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8,
               frameon=False)


def _torque_panels(fig, n: int):  # type: ignore[no-untyped-def]
    """A grid of n panels (one column up to two joints, two up to four, else three), x shared;
    tick labels on the lowest panel of each column."""
    ncols = 1 if n <= 2 else 2 if n <= 4 else 3
    nrows = -(-n // ncols)
    axs = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    for k in range(n, nrows * ncols):
        axs.flat[k].remove()
    for k in range(n):
        ax = axs.flat[k]
        ax.tick_params(labelbottom=k + ncols >= n)
    return [axs.flat[k] for k in range(n)], ncols


def plot_distributions(result: SweepResult, factory: MemberFactory, out: Path) -> list[Path]:
    """Box plots (every member a dot) of RMS ||e|| and each joint's peak |tau_i| per setting."""
    spec, t = result.spec, result.table
    if spec.samples < 2 and not spec.random:
        return []
    t = t[t["ok"]]
    if t.empty:  # every member failed: no distribution to draw (summary.md says so)
        return []
    plt = pyplot()
    groups, xlabel, held = _box_groups(result, t)
    fig, ax = plt.subplots(layout="constrained")
    scale, unit = rms_unit(result)
    _boxes(ax, groups, lambda sub: sub["rms_norm"] * scale)
    _fit_ticks(fig, [ax], len(groups), 1, 4.2)
    ax.set_ylabel(rf"RMS $\|e\|$ [{unit}]")
    ax.set_xlabel(xlabel)
    title = (f"{_plain(spec.name)}: RMS of the tracking error over the {spec.samples} draws "
             "per setting" + (f"\n{held}" if held else ""))
    ax.set_title(wrap_to_width(fig, title, TITLE_SIZE, fig.get_figwidth() - 1.2),
                 fontsize=TITLE_SIZE)
    _colour_legend(fig, groups)
    files = [save_figure(fig, out / "dist_rms.png", DPI)]

    joints = factory.joints
    prismatic = prismatic_joints(result)
    lim = np.asarray(result.effort_limit, dtype=float)
    fig = plt.figure(layout="constrained")
    axs, ncols = _torque_panels(fig, len(joints))
    for i, (ax, j) in enumerate(zip(axs, joints)):
        _boxes(ax, groups, lambda sub, j=j: sub[f"peak_tau.{j}"])
        ax.axhline(lim[i], color="k", ls="--", lw=1.0)
        low, high = ax.get_ylim()
        ax.set_ylim(low, max(high, 1.15 * lim[i]))  # room for the tau_M label above its line
        unit = "N" if j in prismatic else "N.m"  # a prismatic joint's effort is a force
        ax.text(0.99, lim[i], rf"$\tau_{{{i + 1}M}} = {lim[i]:g}$ {unit}",
                transform=ax.get_yaxis_transform(), ha="right", va="bottom", fontsize=8)
        ax.set_title(f"{_plain(j)}", fontsize=9, loc="left")
        ax.set_ylabel(rf"peak $|\tau_{{{i + 1}}}|$ [{unit}]")
    _fit_ticks(fig, axs, len(groups), ncols, 2.9 * -(-len(joints) // ncols) + 0.8)
    for ax in axs[-ncols:]:  # the lowest panel of each column shows the tick labels
        ax.set_xlabel(xlabel)
    what = ("force" if prismatic >= set(joints) else "torque (force)") if prismatic else "torque"
    title = (f"{_plain(spec.name)}: peak {what} per joint over the draws ($\\tau_M$ dashed)"
             + (f"\n{held}" if held else ""))
    fig.suptitle(wrap_to_width(fig, title, TITLE_SIZE, fig.get_figwidth() - 0.3),
                 fontsize=TITLE_SIZE)
    _colour_legend(fig, groups)
    files.append(save_figure(fig, out / "dist_peak_torque.png", DPI))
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
