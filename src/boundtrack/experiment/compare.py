"""What the certificate buys: the bounded law beside the controllers users would pick instead.

:func:`compare` runs an experiment's initial error and a sweep of larger ones with

- the experiment's bounded instance of Eq. (14) under certified gains: the experiment's when
  :func:`~boundtrack.analysis.certificate.certify` holds for them, by the analytic bound or,
  where that fails, the tight one (``certify --method tight``, whose designed files hold only
  by it), else :func:`~boundtrack.analysis.certificate.design_gains` on the tightest of the two;
- ``computed_torque``, PD+ (``loria_ortega``, Eq. (39)) and ``saturated_pd_gravity``
  (:mod:`boundtrack.control.baselines`), each tuned to the same closed-loop bandwidth;

every one with ``clip = true`` (the applied torque saturated at tau_M, as an actuator does),
through the same sampled-data simulator at the experiment's rate.

Same bandwidth: per joint i, the bounded law linearised at e = xi = 0 has the stiffness
k_i = k_pi sat'(0; k_ei) and the damping d_i = k_di sat'(0; k_xi,i) [N.m/rad, N.m.s/rad]; with
m_i = M_ii(q_d(0)) [kg.m^2] the joint's inertia at the start, its natural frequency is
omega_i = sqrt(k_i / m_i) [rad/s] and its damping ratio zeta_i = d_i / (2 sqrt(k_i m_i)). Each
baseline gets the same omega_i and zeta_i: computed torque K_p = omega^2 [1/s^2],
K_d = 2 zeta omega [1/s]; PD+ k_p = m omega^2 = k_i, k_d = 2 zeta omega m = d_i; saturated PD
the same k_i, d_i through its own saturation (atan) and the bounded law's K_e, K_xi. U is shared.

Per controller and initial error the comparison reports the RMS error (Eqs. (41)-(42)), the
settling time (:func:`~boundtrack.analysis.metrics.adjusting_time`), the share of time spent
clipped (|tau_i| at tau_iM), the peak torque demanded before the clip (the law evaluated unclipped
at the recorded states) and whether the run converged (:func:`~boundtrack.analysis.metrics
.unconverged`).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._checks import check_number
from .._io import write_text_atomic
from .._plotting import pyplot, save_figure
from ..analysis import metrics
from ..analysis.certificate import (
    METHODS,
    Feedforward,
    bound_feedforward,
    certify,
    design_gains,
)
from ..analysis.tight import TIME_LIMIT as TIGHT_TIME_LIMIT
from ..control.law import CONTROLLERS, Gains, TrackingController, make_controller
from ..control.saturation import get_saturation
from ..errors import ConfigError, InputError, SimulationError
from ..model.dynamics import mass_matrix
from ..sim.run import Run
from ..sim.sampled import simulate_sampled
from .config import Experiment

#: Initial offsets of the sweep [rad, or m on prismatic joints], clipped to the joint limits.
DEFAULT_OFFSETS = (0.1, 0.5, 1.0, 2.0)
#: The baselines compared with the bounded law, and how the table names them.
BASELINES = {
    "computed_torque": "computed torque",
    "loria_ortega": "PD+ (loria_ortega)",
    "saturated_pd_gravity": "saturated PD + G",
}


@dataclass(frozen=True)
class Bandwidth:
    """Per joint, the bounded law linearised at e = xi = 0 (module docstring): inertia m_i
    [kg.m^2], stiffness k_i [N.m/rad], damping d_i [N.m.s/rad], omega_i [rad/s], zeta_i."""

    inertia: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray

    @property
    def omega(self) -> np.ndarray:
        return np.sqrt(self.stiffness / self.inertia)

    @property
    def zeta(self) -> np.ndarray:
        return self.damping / (2.0 * np.sqrt(self.stiffness * self.inertia))


def bandwidth(controller: TrackingController, theta: np.ndarray) -> Bandwidth:
    """The linearised closed loop of ``controller`` at the joint angles ``theta`` [rad]."""
    g, sat, robot = controller.gains, controller.saturation, controller.robot
    zero = np.zeros(robot.nv)
    inertia = np.diag(mass_matrix(robot, robot.configuration(theta))).copy()
    return Bandwidth(inertia, g.kp * sat.derivative(zero, g.ke), g.kd * sat.derivative(zero, g.kxi))


def matched_gains(name: str, bw: Bandwidth, reference: Gains) -> Gains:
    """Gains of the baseline ``name`` giving the linearised loop ``bw`` (module docstring):
    computed torque's K_p [1/s^2], K_d [1/s]; for the others k_p, k_d [N.m] through the
    controller's saturation, with K_e, K_xi = 1 where it fixes them, else the reference's."""
    joints, u = reference.joint_names, reference.u
    if name == "computed_torque":
        return Gains.for_robot(joints, kp=bw.omega**2, kd=2.0 * bw.zeta * bw.omega, u=u)
    spec = CONTROLLERS.get(name)
    sat = get_saturation(spec.saturation)
    ones = np.ones(len(joints))
    ke, kxi = (ones, ones) if spec.fixed_error_gain else (reference.ke, reference.kxi)
    zero = np.zeros(len(joints))
    return Gains.for_robot(joints, kp=bw.stiffness / sat.derivative(zero, ke),
                           kd=bw.damping / sat.derivative(zero, kxi), ke=ke, kxi=kxi, u=u)


def unit_label(robot, unit: str) -> str:  # noqa: ANN001
    """``unit`` (a revolute joint's: N.m, rad, kg.m^2 ...) as a header over all of ``robot``'s
    joints: itself, its linear form (N, m, kg) when every joint is prismatic, else e.g.
    ``"N.m; N on quill"``. A unit without an angle or a moment (1/s^2) is the same on both."""
    linear = unit.replace("kg.m^2", "kg").replace("N.m", "N").replace("rad", "m")
    prismatic = [j for j, r in zip(robot.joint_names, robot.revolute) if not r]
    if linear == unit or not prismatic:
        return unit
    if len(prismatic) == robot.nv:
        return linear
    return f"{unit}; {linear} on {', '.join(prismatic)}"


def position_label(robot) -> str:  # noqa: ANN001
    """The unit of an offset or an error over all joints: rad, m, or "rad or m" on a mixed arm."""
    if robot.revolute.all():
        return "rad"
    return "m" if not robot.revolute.any() else "rad or m"


@dataclass(frozen=True)
class Contender:
    """One controller of the comparison: its table label, the controller and, for the bounded
    law, its certified per-joint bound of |tau_i| [N.m or N] (None for the baselines)."""

    label: str
    controller: TrackingController
    bound: np.ndarray | None = None


def check_reference(ex: Experiment) -> None:
    """Raise ConfigError unless the experiment's controller is a bounded instance of Eq. (14)
    (the law the baselines are compared with)."""
    spec = CONTROLLERS.get(ex.controller_name)
    if spec.controller_class is not None or not get_saturation(spec.saturation).bounded:
        bounded = [n for n, s in CONTROLLERS.items()
                   if s.controller_class is None and get_saturation(s.saturation).bounded]
        raise ConfigError(
            f"{ex.source or ex.name}: compare needs a bounded instance of Eq. (14) as the "
            f"experiment's controller, got controller = {ex.controller_name!r}; use one of "
            f"{', '.join(bounded)} (the baselines are run beside it)")


def reference_controller(ex: Experiment, note: Callable[[str], None] | None = None
                         ) -> tuple[TrackingController, str, Feedforward]:
    """The experiment's bounded law under certified gains, where the gains come from
    (``"experiment"`` when they are certified, else ``"designed"``) and the feedforward bound
    that certifies them: the analytic one, or the tight one where the analytic fails (module
    docstring). ``note`` is told, in a sentence, before the tight search starts (it may take
    up to its time limit)."""
    check_reference(ex)
    ctrl = ex.controller()
    for method in METHODS:  # the analytic bound first: the tight search only where it fails
        if method != "analytic" and note is not None:
            note(f"the analytic bound does not certify {ex.name}'s gains: searching the tight "
                 f"bound (certify --method tight, up to {TIGHT_TIME_LIMIT:g} s)")
        fw = bound_feedforward(ex.robot, ex.trajectory, ex.duration, method=method,
                               within_limits=ex.within_limits, coulomb=ctrl.compensate_coulomb)
        if certify(ctrl, ex.trajectory, ex.duration, margin=ex.margin, feedforward=fw).certified:
            return ctrl, "experiment", fw
    gains = design_gains(ctrl, ex.trajectory, ex.duration, margin=ex.margin, feedforward=fw)
    return ctrl.replaced(gains=gains), "designed", fw


def contenders(ex: Experiment, note: Callable[[str], None] | None = None
               ) -> tuple[list[Contender], Bandwidth, str]:
    """The bounded law (certified) and each baseline at its bandwidth, the bandwidth, and where
    the bounded law's gains come from (``note``: :func:`reference_controller`'s)."""
    ref, source, fw = reference_controller(ex, note)
    cert = certify(ref, ex.trajectory, ex.duration, feedforward=fw)
    bw = bandwidth(ref, ex.trajectory.evaluate(0.0)[0])
    out = [Contender(f"{ref.name} (certified)", ref, np.array([j.bound for j in cert.joints]))]
    for name, label in BASELINES.items():
        out.append(Contender(label, make_controller(
            name, ex.robot, matched_gains(name, bw, ref.gains),
            compensate_coulomb=ex.compensate_coulomb)))
    return out, bw, source


@dataclass(frozen=True)
class Case:
    """One initial state: its label, the offset asked for (None: the experiment's own) and
    q(0) [rad or m]."""

    label: str
    offset: float | None
    q0: np.ndarray


def cases(ex: Experiment, offsets: Sequence[float]) -> list[Case]:
    """The experiment's q(0), then q(0) = q_d(0) + s_i d for each offset d, with s_i the sign of
    the experiment's q_i(0) - q_di(0) (+1 where it is 0), turned to the other side where that
    side has more room, and clipped to the joint limits. An offset giving a q(0) already there
    (the experiment's own, or a smaller offset's clipped to the same limits) is not run twice:
    that case's label says both (``experiment = <d> rad``, ``1 m = 2 m``); a label ends in
    "(limits reached)" where a joint's limits leave less room than the offset."""
    robot = ex.robot
    qd0 = ex.trajectory.evaluate(0.0)[0]
    q0 = ex.initial_state()[0]
    out = [Case("experiment", None, np.array(q0, dtype=float))]
    sign = np.where(q0 - qd0 < 0, -1.0, 1.0)
    room_up, room_down = robot.upper - qd0, qd0 - robot.lower
    short: set[int] = set()  # cases some joint's limits kept from the full offset
    for d in offsets:
        d = check_number(d, "offset", "rad", lower=0.0, strict=True, error=InputError)
        room = np.where(sign > 0, room_up, room_down)
        other = np.where(sign > 0, room_down, room_up)
        s = np.where((room < d) & (other > room), -sign, sign)
        step = np.minimum(d, np.where(s > 0, room_up, room_down))
        q = np.clip(qd0 + s * step, robot.lower, robot.upper)
        label = f"{d:g} {position_label(robot)}"
        same = next((k for k, c in enumerate(out) if np.array_equal(q, c.q0)), None)
        if same is None:
            out.append(Case(label, float(d), q))
            same = len(out) - 1
        else:  # a q(0) already there: not run twice
            old = out[same]
            first = old.offset if old.offset is not None else float(d)
            out[same] = Case(f"{old.label} = {label}", first, old.q0)
        if np.any(step < d):  # a joint's limits left less room than d
            short.add(same)
    return [Case(c.label + " (limits reached)", c.offset, c.q0) if k in short else c
            for k, c in enumerate(out)]


@dataclass
class Outcome:
    """One controller from one initial state: the run (up to a failure) and its figures.

    Per joint: ``rms`` [rad or m], ``settling`` [s] (NaN: never settled), ``clipped`` (share of
    the samples with |tau_i| at tau_iM), ``peak_demanded`` (max |tau_i| of the law before the
    clip) [N.m or N]. ``failure`` is "" unless the run stopped early."""

    contender: str
    case: str
    run: Run
    e0: np.ndarray
    rms: np.ndarray
    rms_norm: float
    settling: np.ndarray
    clipped: np.ndarray
    clipped_any: float
    demanded: np.ndarray
    peak_demanded: np.ndarray
    unconverged: list[str] = field(default_factory=list)
    failure: str = ""

    @property
    def converged(self) -> bool:
        return not self.failure and not self.unconverged

    @property
    def settling_time(self) -> float:
        """The slowest joint's settling time [s] (NaN when one never settles)."""
        return float(np.max(self.settling))


def demanded_torque(controller: TrackingController, run: Run, trajectory) -> np.ndarray:  # noqa: ANN001
    """The law evaluated unclipped at every recorded state of ``run`` [N.m or N], (N, n)."""
    robot = controller.robot
    _, vd, ad = trajectory.evaluate_many(run.t)
    config = robot.configuration(run.q)
    return np.asarray(controller.torque_many(config, run.e, run.xi, vd, ad), dtype=float)


def outcome(contender: Contender, case: Case, run: Run, failure: str, trajectory) -> Outcome:  # noqa: ANN001
    """The figures of one run (module docstring)."""
    ctrl = contender.controller
    lim = ctrl.robot.effort_limit
    demanded = demanded_torque(ctrl, run, trajectory)
    at_limit = np.abs(run.tau) >= lim
    n = run.dof
    short = run.t.size < 2
    return Outcome(
        contender=contender.label, case=case.label, run=run, e0=run.e[0].copy(),
        rms=np.full(n, np.nan) if short else metrics.rms(run),
        rms_norm=float("nan") if short else metrics.rms_norm(run),
        settling=np.full(n, np.nan) if failure else metrics.adjusting_time(run),
        clipped=at_limit.mean(axis=0), clipped_any=float(at_limit.any(axis=1).mean()),
        demanded=demanded, peak_demanded=np.max(np.abs(demanded), axis=0),
        unconverged=[] if failure else metrics.unconverged(run), failure=failure,
    )


@dataclass
class Comparison:
    """Every contender from every initial state (:func:`compare`), with the setting."""

    experiment: Experiment
    contenders: list[Contender]
    cases: list[Case]
    outcomes: list[Outcome]
    bandwidth: Bandwidth
    gains_source: str

    def outcome(self, contender: str, case: str) -> Outcome:
        """The outcome of the contender labelled ``contender`` from the case ``case``."""
        for o in self.outcomes:
            if o.contender == contender and o.case == case:
                return o
        raise InputError(f"no outcome for controller {contender!r} from case {case!r}; "
                         f"controllers: {[c.label for c in self.contenders]}, cases: "
                         f"{[c.label for c in self.cases]}")

    def records(self) -> list[dict[str, object]]:
        """One flat record per outcome (the CSV's rows): aggregates, then per-joint columns."""
        robot = self.experiment.robot
        lim = robot.effort_limit
        out = []
        for o in self.outcomes:
            ratio = o.peak_demanded / lim
            rec: dict[str, object] = {
                "controller": o.contender, "case": o.case,
                "max_abs_e0": float(np.max(np.abs(o.e0))), "rms_norm": o.rms_norm,
                "settling_s": o.settling_time, "clipped_share": o.clipped_any,
                "peak_demanded_over_tau_max": float(np.max(ratio)),
                "converged": o.converged, "failure": o.failure,
            }
            for i, j in enumerate(robot.joint_names):
                pu, eu = robot.position_units[i], robot.effort_units[i]
                rec[f"rms:{j} [{pu}]"] = float(o.rms[i])
                rec[f"settling:{j} [s]"] = float(o.settling[i])
                rec[f"clipped_share:{j}"] = float(o.clipped[i])
                rec[f"peak_demanded:{j} [{eu}]"] = float(o.peak_demanded[i])
            out.append(rec)
        return out

    def to_csv(self) -> str:
        """:meth:`records` as CSV text (SI units, as the column names say)."""
        rows = self.records()
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return buf.getvalue()

    def markdown(self) -> str:
        """The setting, the gains of each contender and the table, as Markdown."""
        setting = "  \n".join(self._setting_lines())  # Markdown line breaks
        return "\n".join([setting, "", *self._gain_lines(), "", *self._table_lines()]) + "\n"

    def _setting_lines(self) -> list[str]:
        ex, bw = self.experiment, self.bandwidth
        robot, ref = ex.robot, self.contenders[0]
        eu = unit_label(robot, "N.m")
        fmt = lambda a: ", ".join(f"{x:.4g}" for x in a)  # noqa: E731
        where = ("the experiment's (certified)" if self.gains_source == "experiment"
                 else "designed by design_gains (the experiment's are not certified)")
        return [
            f"{robot.name}: {ex.duration:g} s of the {ex.trajectory.describe()['type']} "
            f"trajectory, sampled-data control at {ex.rate:g} Hz, every controller clipped at "
            f"tau_M = [{fmt(robot.effort_limit)}] {eu}.",
            f"{ref.label}: gains {where}, certified bound of |tau_i| [{fmt(ref.bound)}] {eu}.",
            f"Same linearised bandwidth for every controller: omega = [{fmt(bw.omega)}] rad/s, "
            f"zeta = [{fmt(bw.zeta)}], with m_i = M_ii(q_d(0)) = [{fmt(bw.inertia)}] "
            f"{unit_label(robot, 'kg.m^2')}.",
        ]

    def _gain_lines(self) -> list[str]:
        fmt = lambda a: "[" + ", ".join(f"{x:.4g}" for x in a) + "]"  # noqa: E731
        robot = self.experiment.robot
        lines = ["| controller | K_p | K_d | K_e | K_xi |", "|---|---|---|---|---|"]
        for c in self.contenders:
            g = c.controller.gains
            spec = CONTROLLERS.get(c.controller.name)
            kp, kd = (unit_label(robot, spec.gain_unit(k)) for k in ("kp", "kd"))
            lines.append(f"| {c.label} | {fmt(g.kp)} {kp} | {fmt(g.kd)} {kd} | {fmt(g.ke)} | "
                         f"{fmt(g.kxi)} |")
        return lines

    def _table_lines(self) -> list[str]:
        robot = self.experiment.robot
        deg = bool(robot.revolute.all())
        unit = "deg" if deg else position_label(robot)
        conv = np.rad2deg if deg else (lambda x: x)
        lines = [f"| initial error | controller | max abs e(0) [{unit}] | RMS of e [{unit}] | "
                 "settling [s] | time clipped | peak demanded / tau_M | converged |",
                 "|---|---|---|---|---|---|---|---|"]
        for o in self.outcomes:
            ratio = o.peak_demanded / robot.effort_limit
            worst = int(np.argmax(ratio))
            settle = "never" if not np.isfinite(o.settling_time) else f"{o.settling_time:.2f}"
            if o.failure:
                conv_text = "no: " + o.failure
            elif o.unconverged:
                bad = [j for j in robot.joint_names if any(f"'{j}'" in u for u in o.unconverged)]
                conv_text = "no (" + ", ".join(bad) + ")"
            else:
                conv_text = "yes"
            lines.append(
                f"| {o.case} | {o.contender} | {conv(float(np.max(np.abs(o.e0)))):.3g} | "
                f"{conv(o.rms_norm):.3g} | {settle} | {100 * o.clipped_any:.1f} % | "
                f"{ratio[worst]:.2f} ({robot.joint_names[worst]}) | {conv_text} |")
        return lines


def run_case(contender: Contender, case: Case, ex: Experiment) -> Outcome:
    """One contender from one initial state, sampled at the experiment's rate, clipped."""
    try:
        run = simulate_sampled(
            contender.controller, ex.trajectory, ex.duration, rate=ex.rate, substeps=ex.substeps,
            q0=case.q0, v0=ex.initial_state()[1], filter_init=ex.filter_init, clip=True,
            metadata={"experiment": ex.name, "compare_case": case.label})
        failure = ""
    except SimulationError as exc:
        if exc.run is None:
            raise
        run, failure = exc.run, str(exc)
    return outcome(contender, case, run, failure, ex.trajectory)


def compare(ex: Experiment, offsets: Sequence[float] = DEFAULT_OFFSETS,
            progress: Callable[[int, int], None] | None = None,
            note: Callable[[str], None] | None = None) -> Comparison:
    """Run the bounded law and each baseline from the experiment's q(0) and each offset
    (module docstring); ``progress(done, total)`` is called after each run, ``note`` with a
    sentence before a long step (the tight search, when the analytic bound does not certify
    the experiment's gains)."""
    if not len(offsets):
        raise InputError("compare needs at least one offset [rad], e.g. 0.1, 0.5, 1, 2")
    group, bw, source = contenders(ex, note)
    todo = cases(ex, offsets)
    results = []
    for case in todo:
        for c in group:
            results.append(run_case(c, case, ex))
            if progress is not None:
                progress(len(results), len(todo) * len(group))
    return Comparison(ex, group, todo, results, bw, source)


#: One colour per contender, in order (the bounded law first).
COLOURS = ("tab:blue", "tab:red", "tab:orange", "tab:green", "tab:purple", "tab:brown")


def plot_comparison(cmp: Comparison, path: Path, case: str | None = None, dpi: int = 130
                    ) -> Path:
    """Error |e_i| (log) and applied torque tau_i vs time, one row per joint, one curve per
    controller, from ``case`` (default: the largest offset); tau_M and the bounded law's
    certified bound drawn. Written atomically to ``path``."""
    plt = pyplot()
    robot = cmp.experiment.robot
    case = case or cmp.cases[-1].label
    n = robot.nv
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.9 * n + 1.2), sharex=True, squeeze=False,
                             layout="constrained")
    for k, c in enumerate(cmp.contenders):
        o = cmp.outcome(c.label, case)
        style = dict(color=COLOURS[k % len(COLOURS)], zorder=3 if k == 0 else 2)  # bounded on top
        for i in range(n):
            axes[i, 0].semilogy(o.run.t, np.maximum(np.abs(o.run.e[:, i]), 1e-9), lw=1.0,
                                label=c.label, **style)
            axes[i, 1].plot(o.run.t, o.run.tau[:, i], lw=0.9, **style)
    _decorate(cmp, axes, case)
    return save_figure(fig, path, dpi)


def _decorate(cmp: Comparison, axes, case: str) -> None:  # noqa: ANN001
    """Limits, bands, labels and the legend of :func:`plot_comparison`."""
    robot = cmp.experiment.robot
    bands = metrics.settling_bands(robot.position_units)
    bound = cmp.contenders[0].bound
    for i, j in enumerate(robot.joint_names):
        pu = robot.position_units[i]
        eu = r"N$\cdot$m" if robot.effort_units[i] == "N.m" else "N"
        ax_e, ax_t = axes[i]
        ax_e.axhline(bands[i], color="0.5", ls=":", lw=0.8)
        ax_e.set_ylabel(rf"$|e_{{{i + 1}}}|$ [{pu}]")
        ax_e.set_ylim(bottom=max(1e-7, 0.1 * bands[i]))
        lim = robot.effort_limit[i]
        for sign in (1, -1):
            ax_t.axhline(sign * lim, color="k", ls="--", lw=0.8)
            if bound is not None:
                ax_t.axhline(sign * bound[i], color=COLOURS[0], ls=":", lw=0.8)
        ax_t.set_ylabel(rf"$\tau_{{{i + 1}}}$ [{eu}]")
        ax_t.set_ylim(-1.15 * lim, 1.15 * lim)
        ax_e.set_title(j, fontsize=9, loc="left")
    for ax in axes[-1]:
        ax.set_xlabel(r"$t$ [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    line2d = pyplot().Line2D
    handles += [line2d([], [], color="k", ls="--", lw=0.8),
                line2d([], [], color=COLOURS[0], ls=":", lw=0.8),
                line2d([], [], color="0.5", ls=":", lw=0.8)]
    labels += [r"$\pm\tau_M$", "certified bound", "settling band"]
    fig = axes[0, 0].figure
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=9, frameon=False)
    fig.suptitle(f"{robot.name}: initial error {case}, sampled at {cmp.experiment.rate:g} Hz, "
                 "torques clipped at " + r"$\tau_M$", fontsize=10)


def write_comparison(cmp: Comparison, out_dir: Path) -> list[Path]:
    """``compare.csv``, ``compare.md`` and ``compare.png`` in ``out_dir``, each atomically."""
    out_dir = Path(out_dir)
    return [write_text_atomic(out_dir / "compare.csv", cmp.to_csv()),
            write_text_atomic(out_dir / "compare.md", cmp.markdown()),
            plot_comparison(cmp, out_dir / "compare.png")]
