"""``boundtrack robots``: the arms known to work, with DOF and per-joint limits."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robots",
        help="list the arms known to work, with DOF and limits",
        description="List the arms boundtrack knows by name (its own 2-DOF arm and fixed-base "
        "arms of example-robot-data), each with its DOF and per-joint limits.",
    )
    p.add_argument("name", nargs="?", help="show one arm's joints in detail")
    p.set_defaults(func=run)


def _fmt(values: object) -> str:
    import numpy as np

    arr = np.asarray(values, dtype=float)
    return " ".join("inf" if not np.isfinite(x) else f"{x:.4g}" for x in arr)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..model.catalog import ARMS, arm_info, list_arms

    if args.name:
        info = arm_info(args.name)
        print(f"{info.name}: {info.description} ({info.dof} DOF)")
        print(f"  URDF: {info.source}")
        if info.locked_joints:
            locked = ", ".join(f"{k} = {v:g}" for k, v in info.locked_joints.items())
            print(f"  locked joints: {locked}")
        print(f"  {'joint':<22}{'tau_M [N.m]':>12}{'|qdot| <= [rad/s]':>19}{'range [rad]':>26}"
              f"{'f_v [N.m.s/rad]':>17}")
        for i, j in enumerate(info.joint_names):
            lo, hi = info.lower[i], info.upper[i]
            limited = np.isfinite(lo) and np.isfinite(hi)
            rng = f"[{lo:.4g}, {hi:.4g}]" if limited else "continuous"
            print(f"  {j:<22}{info.effort_limit[i]:>12g}{info.velocity_limit[i]:>19g}{rng:>26}"
                  f"{info.friction[i]:>17g}")
        return 0
    infos = list_arms()
    w_tau = max(len("tau_M [N.m]"), *(len(_fmt(i.effort_limit)) for i in infos)) + 2
    w_vel = max(len("|qdot| max [rad/s]"), *(len(_fmt(i.velocity_limit)) for i in infos)) + 2
    print(f"{'name':<19}{'DOF':>4}  {'tau_M [N.m]':<{w_tau}}{'|qdot| max [rad/s]':<{w_vel}}"
          "description")
    for info in infos:
        print(f"{info.name:<19}{info.dof:>4}  {_fmt(info.effort_limit):<{w_tau}}"
              f"{_fmt(info.velocity_limit):<{w_vel}}{info.description}")
    print(f"\n{len(ARMS)} arms. 'boundtrack robots NAME' shows one arm's joints; any fixed-base "
          "URDF loads by path.")
    return 0
