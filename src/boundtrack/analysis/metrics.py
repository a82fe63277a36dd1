"""Tracking metrics of a :class:`~boundtrack.sim.run.Run`: pure functions, radians and SI in
and out.

How each is read from the signals (the run's uniform output grid, 1 kHz by default):

- ``rms(run)``: Eq. (41), sqrt((1/T) int_0^T e_i(t)^2 dt) per joint, and ``rms_norm(run)``:
  Eq. (42) with ||e||^2 summed over joints. The integral is the trapezoidal rule on the grid [rad].
- ``adjusting_time(run, band)``: the paper's "period from the start to the moment the tracking
  error e_i just falls into the area of +-0.02 deg". It is read as a settling time: the first grid
  time after which |e_i| stays within the band until the end of the run [s]. (Reading "just falls
  into" as the first entry instead gives times near the first zero crossing, under 2 s for every
  controller, which does not match Table 2's 4.1-8.2 s.) ``nan`` when the error is outside the
  band at the end.
- ``overshoot(run)``: the largest error of the opposite sign to e_i(0) after e_i first crosses zero
  [rad], i.e. how far the joint passes beyond the desired trajectory after the initial offset is
  taken up. 0 when e_i never changes sign.
- ``peak_torque(run)``: max_t |tau_i(t)| on the grid [N.m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim.run import Run

#: The paper's adjusting-time band: +-0.02 deg [rad].
PAPER_BAND = float(np.deg2rad(0.02))


def _trapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.trapezoid(y, t, axis=0)


def rms(run: Run) -> np.ndarray:
    """RMS of each joint's error over the run, Eq. (41) [rad]."""
    T = run.t[-1] - run.t[0]
    return np.sqrt(_trapz(run.e**2, run.t) / T)


def rms_norm(run: Run) -> float:
    """RMS of the error norm ||e||, Eq. (42) [rad]."""
    T = run.t[-1] - run.t[0]
    return float(np.sqrt(_trapz(np.sum(run.e**2, axis=1), run.t) / T))


def adjusting_time(run: Run, band: float = PAPER_BAND) -> np.ndarray:
    """Per joint, the time after which |e_i| stays within ``band`` [rad] to the end [s]."""
    out = np.full(run.dof, np.nan)
    inside = np.abs(run.e) <= band
    for i in range(run.dof):
        outside = np.flatnonzero(~inside[:, i])
        if outside.size == 0:
            out[i] = run.t[0]
        elif outside[-1] + 1 < run.t.size:
            out[i] = run.t[outside[-1] + 1]
    return out


def overshoot(run: Run) -> np.ndarray:
    """Per joint, the largest error of sign opposite to e_i(0) after it first crosses 0 [rad]."""
    out = np.zeros(run.dof)
    for i in range(run.dof):
        e = run.e[:, i]
        s0 = np.sign(e[0])
        if s0 == 0:
            out[i] = float(np.max(np.abs(e)))
            continue
        crossed = np.flatnonzero(np.sign(e) == -s0)
        if crossed.size:
            out[i] = float(np.max(-s0 * e[crossed[0] :]))
    return out


def peak_torque(run: Run) -> np.ndarray:
    """Per joint, max |tau_i| over the run [N.m]."""
    return np.max(np.abs(run.tau), axis=0)


@dataclass(frozen=True)
class Metrics:
    """All metrics of one run (radians, seconds, N.m)."""

    adjusting_time: np.ndarray
    overshoot: np.ndarray
    rms: np.ndarray
    rms_norm: float
    peak_torque: np.ndarray
    final_error: np.ndarray

    def table(self, joint_names: list[str]) -> str:
        """Per-joint text table in the units users read (deg for angles)."""
        w = max([5, *map(len, joint_names)]) + 2
        head = (
            f"{'joint':<{w}}{'adjust [s]':>11}{'overshoot [deg]':>17}{'RMS [deg]':>11}"
            f"{'peak |tau| [N.m]':>18}{'final e [deg]':>15}"
        )
        rows = [head]
        for i, j in enumerate(joint_names):
            rows.append(
                f"{j:<{w}}{self.adjusting_time[i]:>11.3f}{np.rad2deg(self.overshoot[i]):>17.4f}"
                f"{np.rad2deg(self.rms[i]):>11.4f}{self.peak_torque[i]:>18.3f}"
                f"{np.rad2deg(self.final_error[i]):>15.5f}"
            )
        rows.append(f"RMS of ||e||: {np.rad2deg(self.rms_norm):.4f} deg")
        return "\n".join(rows)


def evaluate(run: Run, band: float = PAPER_BAND) -> Metrics:
    """Every metric of ``run``."""
    return Metrics(
        adjusting_time=adjusting_time(run, band),
        overshoot=overshoot(run),
        rms=rms(run),
        rms_norm=rms_norm(run),
        peak_torque=peak_torque(run),
        final_error=run.e[-1].copy(),
    )
