"""The paper's 2-DOF simulation study (section "Simulation example and comparisons").

Setting as printed: the direct-drive arm of ``models/direct_drive_2dof.urdf``, q_d1 and q_d2 of
:func:`~boundtrack.control.trajectories.paper_trajectory`, q(0) = 0 and q̇(0) = 0 (so e(0) =
(5, 10) deg),
K_p = diag{4.5, 4}, K_d = diag{1.5, 0.5}, U = diag{500, 500}, K_e = K_xi = diag{3, 2} for the
proposed controller, T = 10 s, no actuator clipping, filter r(0) = 0 (see
:mod:`boundtrack.control.filter`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..analysis import metrics
from ..control.law import Gains, make_controller
from ..control.trajectories import paper_trajectory
from ..model.catalog import load_robot
from ..model.robot import Robot
from ..sim.run import Run

if TYPE_CHECKING:  # the simulator (and scipy) is imported by the runs, not with the setting
    from ..sim.continuous import Tolerances

DURATION = 10.0  # [s]
KP = (4.5, 4.0)  # [N.m]
KD = (1.5, 0.5)  # [N.m]
U = (500.0, 500.0)  # [1/s]
ERROR_GAINS = (3.0, 2.0)  # K_e = K_xi of the proposed controller
#: K_e = K_xi of the error-gain study, Fig. 2.
FIG2_ERROR_GAINS = ((2.0, 1.0), (3.0, 2.0), (5.0, 1.5))
#: The three controllers of Table 2, in the paper's column order.
CONTROLLERS = ("liu_zhu", "msc", "loria_ortega")
LABELS = {
    "liu_zhu": "Ours (Liu-Zhu, Eq. 38)",
    "msc": "M-S-C's (Eq. 40)",
    "loria_ortega": "L-O's (Eq. 39)",
}

#: table2.csv columns, with units.
COLUMNS = (
    ("adjust_1", "s"),
    ("adjust_2", "s"),
    ("overshoot_1", "deg"),
    ("overshoot_2", "deg"),
    ("rms_1", "deg"),
    ("rms_2", "deg"),
    ("rms_norm", "deg"),
    ("peak_tau_1", "N.m"),
    ("peak_tau_2", "N.m"),
)

#: The paper's Table 2, and the peak torques its text gives ("about 80 and 5 N.m" for the bounded
#: controllers, "about 45 N.m" on L-O's joint 2; L-O's joint-1 peak is not given).
PAPER_TABLE2: dict[str, dict[str, float | None]] = {
    "liu_zhu": dict(
        adjust_1=4.4,
        adjust_2=1.6,
        overshoot_1=0.83,
        overshoot_2=0.87,
        rms_1=1.174,
        rms_2=1.040,
        rms_norm=1.568,
        peak_tau_1=80.0,
        peak_tau_2=5.0,
    ),
    "msc": dict(
        adjust_1=7.7,
        adjust_2=3.3,
        overshoot_1=0.93,
        overshoot_2=0.86,
        rms_1=1.515,
        rms_2=1.228,
        rms_norm=1.950,
        peak_tau_1=80.0,
        peak_tau_2=5.0,
    ),
    "loria_ortega": dict(
        adjust_1=8.2,
        adjust_2=4.1,
        overshoot_1=0.76,
        overshoot_2=1.04,
        rms_1=1.324,
        rms_2=0.987,
        rms_norm=1.651,
        peak_tau_1=None,
        peak_tau_2=45.0,
    ),
}
#: Figures the paper's text gives only approximately ("about").
APPROXIMATE = {"peak_tau_1", "peak_tau_2"}


def paper_gains(
    robot: Robot, controller: str, error_gains: tuple[float, float] | None = None
) -> Gains:
    """The paper's gains for ``controller``; ``error_gains`` sets K_e = K_xi (liu_zhu only)."""
    if controller in ("liu_zhu", "moreno_valenzuela"):
        eg = error_gains or ERROR_GAINS
        return Gains.for_robot(robot, kp=KP, kd=KD, ke=eg, kxi=eg, u=U)
    return Gains.for_robot(robot, kp=KP, kd=KD, u=U)


def run_paper(
    controller: str,
    *,
    error_gains: tuple[float, float] | None = None,
    duration: float = DURATION,
    tolerances: Tolerances | None = None,
    robot: Robot | None = None,
    progress: Callable[[float], None] | None = None,
) -> Run:
    """Simulate one controller of the study as printed (``tolerances``: the simulator's
    defaults, rtol 1e-10 and atol 1e-12, unless given)."""
    from ..sim.continuous import Tolerances, simulate

    robot = robot or load_robot("direct_drive_2dof")
    ctrl = make_controller(controller, robot, paper_gains(robot, controller, error_gains))
    return simulate(
        ctrl,
        paper_trajectory(),
        duration,
        q0=np.zeros(2),
        v0=np.zeros(2),
        filter_init="zero",
        clip=False,
        tolerances=tolerances or Tolerances(),
        progress=progress,
        metadata={"study": "Liu & Zhu 2009, Table 2 / Figs. 1-5"},
    )


def table2_row(run: Run) -> dict[str, float]:
    """The Table 2 figures of one run (s, deg, N.m)."""
    m = metrics.evaluate(run)
    deg = np.rad2deg
    return {
        "adjust_1": float(m.adjusting_time[0]),
        "adjust_2": float(m.adjusting_time[1]),
        "overshoot_1": float(deg(m.overshoot[0])),
        "overshoot_2": float(deg(m.overshoot[1])),
        "rms_1": float(deg(m.rms[0])),
        "rms_2": float(deg(m.rms[1])),
        "rms_norm": float(deg(m.rms_norm)),
        "peak_tau_1": float(m.peak_torque[0]),
        "peak_tau_2": float(m.peak_torque[1]),
    }


@dataclass(frozen=True)
class Study:
    """The study's runs: one per Table 2 controller, and liu_zhu per Fig. 2 error gain."""

    runs: dict[str, Run]
    fig2_runs: dict[tuple[float, float], Run]

    def rows(self) -> dict[str, dict[str, float]]:
        return {name: table2_row(run) for name, run in self.runs.items()}


def run_study(
    duration: float = DURATION,
    tolerances: Tolerances | None = None,
    progress: Callable[[str, float], None] | None = None,
    done: Callable[[str | tuple[float, float], Run], None] | None = None,
) -> Study:
    """All simulations of the study (the Fig. 2 run with K_e = diag{3, 2} is liu_zhu's own),
    Table 2's first. ``done(key, run)`` is called as each run ends: key the controller's name
    for Table 2's runs, the error gains for Fig. 2's others."""
    robot = load_robot("direct_drive_2dof")

    def tick(label: str) -> Callable[[float], None] | None:
        return None if progress is None else (lambda t: progress(label, t))

    def ended(key: str | tuple[float, float], run: Run) -> Run:
        if done is not None:
            done(key, run)
        return run

    runs = {
        c: ended(c, run_paper(c, duration=duration, tolerances=tolerances, robot=robot,
                              progress=tick(c)))
        for c in CONTROLLERS
    }
    fig2: dict[tuple[float, float], Run] = {}
    for eg in FIG2_ERROR_GAINS:
        if eg == ERROR_GAINS:
            fig2[eg] = runs["liu_zhu"]
        else:
            fig2[eg] = ended(eg, run_paper(
                "liu_zhu",
                error_gains=eg,
                duration=duration,
                tolerances=tolerances,
                robot=robot,
                progress=tick(f"liu_zhu K_e={eg}"),
            ))
    return Study(runs=runs, fig2_runs=fig2)
