"""``boundtrack track``: run an experiment file, or a default experiment for a named arm."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from .._io import check_output, write_or_keep, write_text_atomic
from .._progress import progress_bar
from ..analysis import metrics
from ..analysis.certificate import Certificate, certify
from ..control.law import get_controller_spec
from ..errors import BoundtrackError, CheckFailed, InputError, SimulationError
from ..experiment.compare import unit_label
from ..sim.budget import check_samples
from .experiment_args import load
from .plot import check_figure_outputs, plot_runs


def run(args: argparse.Namespace) -> int:
    ex = load(args)  # the trajectory is checked against the limits there
    if args.rate is not None and ex.mode == "continuous":
        raise InputError(f"--rate is the control rate of a sampled-data run, and this one is "
                         f"continuous-time{' (--mode continuous)' if args.mode else ''}: add "
                         "--mode sampled, or set output_rate in the experiment file for the "
                         "samples a continuous run records")
    robot = ex.robot
    rate, what = (ex.output_rate, "output") if ex.mode == "continuous" else (ex.rate, "control")
    check_samples(ex.duration, rate, robot.nv, what=what)  # a run too short: before the setting
    _print_setting(ex)
    eff = robot.effort_units
    out = args.out or Path("results/track") / f"{ex.name}.npz"
    check_output(out, "--out", suffix=".npz")  # every output path, before the work
    if args.write_config is not None:
        check_output(args.write_config, "--write-config", suffix=".toml")
    if args.plot:
        check_figure_outputs(out.parent, [out], "png", "--plot (next to the run file)")
    if args.json is not None:
        check_output(args.json, "--json", suffix=".json")
    bar = progress_bar(round(ex.duration, 3), "simulated s", disable=args.no_progress,
                       desc=ex.name, mininterval=0.25, leave=False,
                       bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} simulated s [{elapsed}]")

    def progress(t: float) -> None:
        bar.update(round(t, 3) - bar.n)

    try:
        result = ex.run(progress=progress)
    except SimulationError as exc:
        failed = _failed(args, ex, out, exc)
        if failed is exc:
            raise  # its cause kept, for --debug
        raise failed from None
    finally:
        bar.close()
    _write_config(args, ex)
    m = metrics.evaluate(result)
    print(m.table(result.joint_names))
    print(_final_error_line(result.e[-1], robot.revolute, result.t[-1]))
    for line in metrics.unconverged(result):  # a warning: the run itself is valid
        print(f"warning: {line}; see docs/default_gains.md for what to change", file=sys.stderr)
    peak = m.peak_torque
    over = [(j, peak[i], robot.effort_limit[i], eff[i]) for i, j in enumerate(robot.joint_names)
            if peak[i] > robot.effort_limit[i]]
    ratio = np.max(peak / robot.effort_limit)
    print(f"peak |tau_i| / tau_iM: max {ratio:.3f} "
          + ("(every joint inside its effort limit)" if not over else "(LIMIT EXCEEDED)"))
    certified = _record_certificate(ex, args, result)
    if ex.within_limits:
        inside, line = _inside_limits(result, robot)
        result.metadata["certified_region"] = "joint limits" if inside else "none"
        print(line, file=sys.stdout if inside else sys.stderr)
    write_or_keep(out, result.save, "run")
    print(f"run saved to {out}")
    figures = plot_runs([result], [out], out.parent) if args.plot else []
    if figures:
        print(f"figures written to {out.parent}/: " + ", ".join(f.name for f in figures))
    if args.json is not None:
        written = [out, *([args.write_config] if args.write_config else []), *figures]
        report = _report(ex, result, m, written) | {"certified": certified}
        write_text_atomic(args.json, json.dumps(report, indent=2))
        print(f"report written to {args.json}")
    if args.view:
        from ..viewer import replay  # the browser viewer (meshcat, tornado): only for --view

        replay(result)
    if over:
        raise CheckFailed("; ".join(
            f"joint {j!r}: peak |tau| {p:.4g} {u} exceeds its effort limit {lim:g} {u}"
            for j, p, lim, u in over
        ) + " (certify the setting first: boundtrack certify, or set clip = true)")
    return 0


def _record_certificate(ex, args: argparse.Namespace, result) -> bool | None:  # noqa: ANN001
    """The setting's certified bound into the run's metadata (for its torque figure), and a
    warning when the gains are not certified, though this run stayed inside: whether they
    are (None for a law without a bound)."""
    cert = _certificate(ex)
    bound = _bound_of(cert)
    if bound is not None:
        result.metadata["certified_bound"] = bound
    hint = _uncertified(cert, ex, args, "; this run's torque stayed inside, but nothing "
                        "guarantees it from another initial error")
    if hint:
        print(f"warning: {hint}", file=sys.stderr)
    return None if cert is None else not hint


def _print_setting(ex) -> None:  # noqa: ANN001
    """The experiment's first lines: arm, controller, simulation, gains, certified region."""
    robot, g = ex.robot, ex.gains
    print(f"{robot.name}: {robot.nv} DOF, {ex.controller_name} controller, {ex.mode} "
          + (f"at {ex.rate:g} Hz" if ex.mode == "sampled" else "time (LSODA)")
          + f", {ex.duration:g} s, trajectory {ex.trajectory.title()}"
          + (", dry friction F_c compensated in the feedforward" if ex.compensate_coulomb else ""))
    spec = get_controller_spec(ex.controller_name)  # computed_torque reads K_p in 1/s^2
    rows = [(name, unit_label(robot, spec.gain_unit(key)), getattr(g, key), digits)
            for name, key, digits in (("K_p", "kp", 4), ("K_d", "kd", 4), ("K_e", "ke", 3),
                                      ("K_xi", "kxi", 3), ("U", "u", 4))]
    width = max(len(f"{name} [{unit}]") for name, unit, _, _ in rows)
    for name, unit, value, digits in rows:  # every gain with its unit
        print(f"  {f'{name} [{unit}]':<{width}}  = {np.array2string(value, precision=digits)}")
    if ex.within_limits:
        print("  certified within the joint limits (the torque bound holds while q stays inside "
              "the position limits)" + (f", since {ex.region_note}" if ex.region_note else ""))


def _report(ex, result, m, written: list[Path]) -> dict[str, object]:  # noqa: ANN001
    """What ``--json`` writes: the setting, the metrics per joint (with units), the bound, the
    convergence verdicts and the files written."""
    robot = ex.robot
    units = robot.position_units
    joints = {}
    for i, j in enumerate(robot.joint_names):
        joints[j] = {
            "unit": units[i],
            "effort_unit": robot.effort_units[i],
            "adjusting_time_s": _number(m.adjusting_time[i]),
            "overshoot": _number(m.overshoot[i]),
            "rms": _number(m.rms[i]),
            "final_error": _number(result.e[-1, i]),
            "peak_torque": _number(m.peak_torque[i]),
            "effort_limit": _number(robot.effort_limit[i]),
        }
    bound = result.metadata.get("certified_bound")
    return {
        "robot": robot.name,
        "controller": ex.controller_name,
        "compensate_coulomb": ex.compensate_coulomb,
        "mode": ex.mode,
        "rate_hz": ex.rate if ex.mode == "sampled" else None,
        "duration_s": _number(result.duration),
        "success": bool(result.success),
        "gains": ex.gains.to_dict(),
        "joints": joints,
        "rms_norm": _number(m.rms_norm),
        "certified_bound": bound,
        "unconverged": metrics.unconverged(result),
        "files": [str(p) for p in written],
    }


def _number(x: float) -> float | None:
    """A float for JSON (NaN, e.g. a joint that never settles, is null)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _write_config(args: argparse.Namespace, ex) -> None:  # noqa: ANN001
    """``--write-config``: the experiment run, as TOML (its files relative to the TOML's folder)."""

    if args.write_config is not None:
        write_text_atomic(args.write_config, ex.to_toml(f"boundtrack experiment ({ex.source})",
                                                        relative_to=args.write_config.parent))
        print(f"experiment written to {args.write_config}")


def _certificate(ex) -> Certificate | None:  # noqa: ANN001
    """The certificate of Eqs. (15)-(16) of the experiment's law and gains; None when the law
    has no finite bound (an unbounded saturation) or cannot be certified."""
    try:
        ctrl = ex.controller()
        if not math.isfinite(float(ctrl.saturation.p)):
            return None
        return certify(ctrl, ex.trajectory, ex.duration, within_limits=ex.within_limits)
    except BoundtrackError:
        return None


def _bound_of(cert: Certificate | None) -> list[float] | None:
    """Per joint, the certified bound of |tau_i| [N.m or N] for the plots' torque figure; None
    without a finite one."""
    if cert is None:
        return None
    bound = [j.bound for j in cert.joints]
    return bound if all(math.isfinite(b) for b in bound) else None


def _failed(args: argparse.Namespace, ex, out: Path,  # noqa: ANN001
            exc: SimulationError) -> SimulationError:
    """What ``track`` does when the run fails: the run up to the failure saved (and drawn with
    --plot), the --write-config file and the --json report (success false, the error) written;
    the error to raise, with what it adds when the gains are not certified."""
    written: list[Path] = []
    kept = exc.run is not None and len(exc.run.t) > 0
    cert = _certificate(ex)
    if kept:  # keep the data up to the failure, with the bound as a finished run has it
        bound = _bound_of(cert)
        if bound is not None:
            exc.run.metadata["certified_bound"] = bound
        written.append(exc.run.save(out))
        print(f"the run up to t = {exc.run.t[-1]:g} s (success = False) saved to {out}")
        if args.plot:  # the figures say where and why the run stopped
            figures = plot_runs([exc.run], [out], out.parent)
            written += figures
            print(f"figures written to {out.parent}/: " + ", ".join(f.name for f in figures))
    _write_config(args, ex)
    hint = _uncertified(cert, ex, args)
    error = SimulationError(f"{exc}; {hint}", exc.time, exc.run) if hint else exc
    if args.json is not None:  # the report says it failed, why, and what it kept
        written += [args.write_config] if args.write_config else []
        report = (_report(ex, exc.run, metrics.evaluate(exc.run), written) if kept else
                  {"robot": ex.robot.name, "controller": ex.controller_name, "success": False,
                   "files": [str(p) for p in written]})
        report |= {"error": str(error), "failed_at_s": exc.time}
        write_text_atomic(args.json, json.dumps(report, indent=2))
        print(f"report written to {args.json}")
    return error


def _uncertified(cert: Certificate | None, ex, args: argparse.Namespace,  # noqa: ANN001
                 meaning: str = "") -> str:
    """What ``track`` says when the setting's gains are not certified (Eq. (16) bounds a
    joint's torque above tau_M): the joint, its bound and limit, ``meaning``, and the command
    that designs gains; "" when they are certified or the law has no bound (``cert`` None)."""
    if cert is None:
        return ""
    bad = [j for j in cert.joints if not j.certified]
    if not bad:
        return ""
    j = max(bad, key=lambda j: j.bound / j.tau_max)
    what = str(args.config) if args.config is not None else f"--robot {args.robot}"
    return (f"the gains are not certified: on joint {j.joint!r} the torque bound of Eq. (16) is "
            f"{j.bound:.4g} {j.unit}, above its limit tau_M = {j.tau_max:g} {j.unit}"
            + (f" (and {len(bad) - 1} other joint(s))" if len(bad) > 1 else "") + meaning
            + f"; boundtrack certify {what} --design proposes certified gains")


def _inside_limits(result, robot) -> tuple[bool, str]:  # noqa: ANN001
    """Whether q stayed inside the position limits (what a certificate within the limits
    assumes), and the line that says so."""

    out = (result.q < robot.lower) | (result.q > robot.upper)
    if not out.any():
        return True, ("q stayed inside the joint limits: the certificate within the limits "
                      "covers this run")
    k, i = np.argwhere(out)[0]
    unit = robot.position_units[i]
    return False, (
        f"warning: joint {robot.joint_names[i]!r} left its limits [{robot.lower[i]:.4g}, "
        f"{robot.upper[i]:.4g}] {unit} at t = {result.t[k]:g} s (q = {result.q[k, i]:.4g} "
        f"{unit}): the certificate within the joint limits does not cover this run"
    )


def _final_error_line(final, revolute, t_end: float) -> str:  # noqa: ANN001
    """``final tracking error: max |e_i| = ...`` in rad (and deg) over the revolute joints and
    in m over the prismatic ones."""

    parts = []
    if revolute.any():
        top = float(np.max(np.abs(final[revolute])))
        parts.append(f"{top:.3e} rad ({np.rad2deg(top):.4f} deg)")
    if (~revolute).any():
        top = float(np.max(np.abs(final[~revolute])))
        parts.append(f"{top:.3e} m" + (" on the prismatic joints" if revolute.any() else ""))
    return f"final tracking error: max |e_i| = {', '.join(parts)} at t = {t_end:g} s"
