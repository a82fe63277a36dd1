"""``boundtrack certify``: the a-priori torque certificate (Eqs. (15)-(16)) and gain design."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from .._checks import check_number
from .._io import check_output, write_or_keep, write_text_atomic
from .._progress import progress_bar
from ..analysis.certificate import (
    Feedforward,
    attained,
    bound_feedforward,
    certify,
    design_gains,
    proposition1,
)
from ..control.law import TrackingController
from ..errors import CheckFailed, InputError
from ..experiment.config import Experiment
from .experiment_args import load


def _print_certificate(cert, ex) -> None:  # noqa: ANN001
    tb = cert.trajectory_bounds
    print(f"{cert.robot}: {len(cert.joints)} joints, saturation {cert.saturation} "
          f"(p = {cert.p:.4g}), {ex.duration:g} s, margin {100 * cert.margin:g} %")
    print(f"method: {cert.method}")
    print(f"region certified: {cert.region}"
          + ("; gravity bounded over that box only, so the certificate covers runs whose q stays "
             "inside the position limits" if ex.within_limits else ""))
    if ex.region_note:
        print(f"  (the default experiment certifies within the joint limits, since "
              f"{ex.region_note})")
    if not cert.time_guaranteed:
        print("  note: this trajectory has no analytic jerk bound; its time maxima are estimates")
    mixed = not ex.robot.revolute.all()
    u = ("[rad, m]", "[rad/s, m/s]", "[rad/s^2, m/s^2]") if mixed else ("rad", "rad/s", "rad/s^2")
    print(f"Eq. (9): ||q_d||max <= {tb.q_norm:.4g} {u[0]}, ||q̇d||max <= {tb.qd_norm:.4g} "
          f"{u[1]}, ||q̈d||max <= {tb.qdd_norm:.4g} {u[2]}")
    print(f"Eq. (16) terms per joint [{'N.m, or N on prismatic joints' if mixed else 'N.m'}]; "
          "'bound' = max over t of the feedforward bound + (kp+kd)p, the certified value "
          "(<= Eq. (16))"
          + ("; F_c = the dry friction the law compensates, beyond Eq. (14)'s F_v q̇d"
             if any(j.coulomb_term for j in cert.joints) else "") + ":")
    print(cert.table())
    if cert.tight is not None:
        _print_tight(cert.tight, ex)
    if cert.attained is not None:
        a, mb = cert.attained, cert.model_bounds
        print(f"tightness (sampled maxima inside the limits, {a.samples} samples + local search):")
        for i, j in enumerate(ex.robot.joint_names):
            print(f"  {j}: ||M_i|| {a.m_row[i]:.4g} of bound {mb.m_row[i]:.4g}; |G_i| "
                  f"{a.G[i]:.4g} of {mb.G[i]:.4g}; ||Gamma_i|| {a.k_c_row[i]:.4g} of "
                  f"{mb.k_c[i]:.4g}")


def _print_tight(tb, ex) -> None:  # noqa: ANN001
    """Per joint: the tight feedforward bound, the best value attained, where, and the ratio."""
    robot = ex.robot
    state = "converged" if tb.converged.all() else (
        "budget reached on " + ", ".join(j for j, c in zip(robot.joint_names, tb.converged)
                                        if not c) + " (the bound holds, less tight)")
    print(f"tight bound of the feedforward part over {tb.region}: {tb.boxes} boxes in "
          f"{tb.seconds:.1f} s, {state}; per joint the certified bound, the best value the arm "
          "attains (at q, t) and their ratio:")
    w = max(8, *(len(j) for j in robot.joint_names)) + 2
    print(f"  {'joint':<{w}}{'bound':>10}{'attained':>10}{'ratio':>8}  unit  at t [s]  at q "
          "[rad or m]")
    for i, j in enumerate(robot.joint_names):
        q = np.array2string(tb.where_q[i], precision=3, separator=", ", max_line_width=200)
        print(f"  {j:<{w}}{tb.bound[i]:>10.4f}{tb.attained[i]:>10.4f}{tb.ratio[i]:>8.4f}  "
              f"{robot.effort_units[i]:<4}  {tb.where_t[i]:>8.3f}  {q}")


def _feedforward(ex: Experiment, ctrl: TrackingController, method: str, limit: float | None,
                 quiet: bool) -> Feedforward:
    """The feedforward bound by ``method``; the tight search shows its time and its worst
    bound / attained ratio so far (a bar on a terminal, a line at start and end elsewhere)."""
    bar = report = None
    if method == "tight" and not quiet:
        from ..analysis.tight import TIME_LIMIT

        total = TIME_LIMIT if limit is None else limit
        bar = progress_bar(total, "s", desc="tight bound", bar_format="{desc}: {bar}| "
                           "{n:.0f}/{total:.0f} s{postfix}")

        def report(seconds: float, ratio: float) -> None:
            bar.n = min(total, seconds)
            if hasattr(bar, "set_postfix_str"):
                bar.set_postfix_str(f"worst bound / attained {ratio:.3f}", refresh=False)
            bar.update(0)

    try:
        return bound_feedforward(ex.robot, ex.trajectory, ex.duration, method=method,
                                 within_limits=ex.within_limits, time_limit=limit,
                                 coulomb=ctrl.compensate_coulomb, progress=report)
    finally:
        if bar is not None:
            bar.close()


def _check_option_pairs(args: argparse.Namespace) -> None:
    """Options that only shape --design, or the tight search, are refused without it: given
    alone they would be ignored (``--out`` writing nothing)."""
    design_only = [name for name, given in (
        ("--out", args.out is not None), ("--uniform", args.uniform), ("--eq16", args.eq16),
        ("--keep", args.keep != "damping")) if given]
    if design_only and not args.design:
        named = ", ".join(design_only)
        raise InputError(f"{named} go{'es' if len(design_only) == 1 else ''} with --design (the "
                         "file it writes, how it chooses the gains), and without it nothing is "
                         f"designed or written: add --design or leave out {named}")
    if args.time_limit is not None and args.method != "tight":
        raise InputError("--time-limit is the wall time of --method tight's search, and the "
                         f"{args.method} method has none: add --method tight or leave it out")


def run(args: argparse.Namespace) -> int:
    _check_option_pairs(args)
    ex = load(args, for_runs=False)  # it runs nothing: no RK4 substeps to refuse
    margin = args.margin
    if margin is None:
        margin = ex.margin if (ex.margin or not args.design) else 0.05
    if not (0.0 <= margin < 1.0):
        raise InputError(f"--margin must be a fraction in [0, 1), got {margin}")
    out = args.out or Path("results/certify") / f"{ex.name}_designed.toml"
    if args.json is not None:  # every output path, before the work
        check_output(args.json, "--json", suffix=".json")
    if args.design:
        check_output(out, "--out", suffix=".toml")
    limit = args.time_limit
    if limit is not None:
        check_number(limit, "--time-limit", "s", lower=0.0, strict=True)
    ctrl = ex.controller()
    # the feedforward bound does not depend on the gains: one search serves the certificate,
    # the design and the designed gains' certificate
    fw = _feedforward(ex, ctrl, args.method, limit, args.no_progress)
    cert = certify(ctrl, ex.trajectory, ex.duration, margin=margin, with_attained=args.attained,
                   within_limits=ex.within_limits, feedforward=fw)
    _print_certificate(cert, ex)
    at = cert.attained or attained(ex.robot, samples=60, polish=0)
    q0, v0 = ex.initial_state()
    qd0, vd0, _ = ex.trajectory.evaluate(0.0)
    eta = float(np.linalg.norm(np.concatenate((ex.robot.difference(q0, qd0), vd0 - v0))))
    prop = proposition1(ctrl, cert.trajectory_bounds.qd_norm, max(eta, 1e-6), at.k_c)
    print(prop.describe())
    if args.json is not None:
        doc = cert.to_dict() | {"proposition1_estimate": prop.__dict__}
        text = json.dumps(doc, indent=2, default=float)
        write_or_keep(args.json, lambda p: write_text_atomic(p, text), "certificate")
    if args.design:
        gains = design_gains(ctrl, ex.trajectory, ex.duration, margin=margin,
                             per_joint=not args.uniform, against="eq16" if args.eq16 else "bound",
                             within_limits=ex.within_limits, feedforward=fw, keep=args.keep)
        designed = replace(ex, gains=gains, margin=margin)
        check = certify(designed.controller(), ex.trajectory, ex.duration, margin=margin,
                        within_limits=ex.within_limits, feedforward=fw)
        how = ("one factor for all joints" if args.uniform else "per joint") + (
            ", against the printed Eq. (16)" if args.eq16 else "") + (
            ", on the tight bound" if fw.method == "tight" and not args.eq16 else "")
        header = (f"gains designed by boundtrack certify --design ({how}, margin "
                  f"{100 * margin:g} %) from {ex.source}\nlargest K_p, K_d keeping each joint's "
                  + ("Eq. (16) right-hand side" if args.eq16 else "certified bound")
                  + " <= (1 - margin) tau_M, "
                  + ("k_d/sqrt(k_p) (damping ratios) kept" if args.keep == "damping"
                     else "k_p/k_d ratios kept"))
        write_or_keep(out, lambda p: write_text_atomic(
            p, designed.to_toml(header, relative_to=Path(p).parent)), "designed experiment")
        print(f"designed gains ({how}, margin {100 * margin:g} %):")
        eff_label = ex.robot.effort_label
        print(f"  K_p [{eff_label}] = {np.array2string(gains.kp, precision=5)}")
        print(f"  K_d [{eff_label}] = {np.array2string(gains.kd, precision=5)}")
        print(f"  certified: {check.certified} (largest bound / tau_M = "
              f"{max(j.bound / j.tau_max for j in check.joints):.4f})")
        print(f"written to {out}")
        return 0
    if not cert.certified and not np.isfinite(cert.p):
        raise CheckFailed(
            f"controller {ex.controller_name!r} has no torque bound (saturation "
            f"{cert.saturation}, p = inf): no gains satisfy Eq. (16); use a bounded instance "
            "(liu_zhu, msc, loria_nijmeijer, moreno_valenzuela)"
        )
    if not cert.certified:
        raise CheckFailed("; ".join(
            f"joint {j.joint!r} is not certified: bound {j.bound:.4g} {j.unit} vs tau_M = "
            f"{j.tau_max:g} {j.unit}" + (f" less {100 * margin:g} %" if margin else "")
            for j in cert.joints if not j.certified
        ) + " (lower K_p, K_d; try boundtrack certify --design)")
    with_margin = f" with a {100 * margin:g} % margin" if margin else ""
    print(f"certified: every joint's torque stays below its limit{with_margin}, whatever the "
          "initial error" + (", while q stays inside the joint limits"
                             if ex.within_limits else ""))
    return 0
