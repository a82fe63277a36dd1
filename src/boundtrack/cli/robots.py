"""``boundtrack robots``: the arms known to work, with DOF and per-joint limits."""

from __future__ import annotations

import argparse
import json

import numpy as np

from ..model.catalog import ARMS, ArmInfo, arm_info, list_arms


def _fmt(values: object, units: list[str] | None = None, linear: str = "") -> str:
    """Numbers joined by spaces; with ``units``, those of prismatic joints ("m") get ``linear``
    (their own unit, the header's being the revolute one)."""

    arr = np.asarray(values, dtype=float)
    units = units or ["rad"] * arr.size
    return " ".join(("inf" if not np.isfinite(x) else f"{x:.4g}")
                    + (linear if u == "m" else "") for x, u in zip(arr, units))


def _units(position_unit: str) -> tuple[str, str, str, str]:
    """(position, velocity, effort, viscous friction) units of a joint whose position is in
    ``position_unit`` ("m": prismatic, else revolute)."""
    return (("m", "m/s", "N", "N.s/m") if position_unit == "m"
            else ("rad", "rad/s", "N.m", "N.m.s/rad"))


def _as_dict(info: ArmInfo, detail: bool) -> dict[str, object]:
    """One arm as plain data, every limit per joint with its unit."""
    doc: dict[str, object] = {"name": info.name, "dof": info.dof, "description": info.description}
    joints = []
    for i, j in enumerate(info.joint_names):
        pos, vel, eff, fric = _units(info.units[i])
        joints.append({
            "name": j, "type": "prismatic" if pos == "m" else "revolute",
            "effort_limit": float(info.effort_limit[i]), "effort_unit": eff,
            "velocity_limit": float(info.velocity_limit[i]), "velocity_unit": vel,
            "lower": _number(info.lower[i]), "upper": _number(info.upper[i]),
            "position_unit": pos,
            "friction": float(info.friction[i]), "friction_unit": fric,
        })
    doc["joints"] = joints
    if detail:
        doc |= {"urdf": info.source, "locked_joints": dict(info.locked_joints),
                "locked": list(info.locked)}
    return doc


def _number(x: float) -> float | None:
    """A limit as JSON: None for an unlimited (continuous) joint."""
    return float(x) if np.isfinite(x) else None


def run(args: argparse.Namespace) -> int:
    if args.json:
        infos = [arm_info(args.name)] if args.name else list_arms()
        doc = _as_dict(infos[0], True) if args.name else [_as_dict(i, False) for i in infos]
        print(json.dumps(doc, indent=2))
        return 0
    if args.name:
        info = arm_info(args.name)
        print(f"{info.name}: {info.description} ({info.dof} DOF)")
        print(f"  URDF: {info.source}")
        if info.locked:
            print(f"  locked joints: {', '.join(info.locked)}")
        rows = [("joint", "tau_M", "|qdot| <=", "range", "f_v")]
        for i, j in enumerate(info.joint_names):
            lo, hi = info.lower[i], info.upper[i]
            pos, vel, eff, fric = _units(info.units[i])
            limited = np.isfinite(lo) and np.isfinite(hi)
            rows.append((j, f"{info.effort_limit[i]:.4g} {eff}",
                         f"{info.velocity_limit[i]:.4g} {vel}",
                         f"[{lo:.4g}, {hi:.4g}] {pos}" if limited else "continuous",
                         f"{info.friction[i]:.4g} {fric}"))
        # each column as wide as its widest cell, two spaces apart: no cell runs into the next
        widths = [max(len(r[k]) for r in rows) for k in range(5)]
        for r in rows:
            print("  " + r[0].ljust(widths[0])
                  + "".join("  " + r[k].rjust(widths[k]) for k in range(1, 5)))
        return 0
    infos = list_arms()
    taus = [_fmt(i.effort_limit, i.units, "N") for i in infos]
    vels = [_fmt(i.velocity_limit, i.units, "m/s") for i in infos]
    w_tau = max(len("tau_M [N.m]"), *map(len, taus)) + 2
    w_vel = max(len("|qdot| max [rad/s]"), *map(len, vels)) + 2
    print(f"{'name':<19}{'DOF':>4}  {'tau_M [N.m]':<{w_tau}}{'|qdot| max [rad/s]':<{w_vel}}"
          "description")
    for info, tau, vel in zip(infos, taus, vels):
        print(f"{info.name:<19}{info.dof:>4}  {tau:<{w_tau}}{vel:<{w_vel}}{info.summary}")
    print(f"\n{len(ARMS)} arms. 'boundtrack robots NAME' shows one arm's joints; any fixed-base "
          "URDF loads by path.")
    return 0
