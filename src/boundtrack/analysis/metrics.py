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
  band at the end. The band is per joint, in the joint's unit: +-0.02 deg (:data:`PAPER_BAND`)
  for revolute joints, +-0.1 mm (:data:`PRISMATIC_BAND`) for prismatic ones, which the paper
  does not cover (0.1 mm is a tenth of a typical 1 mm positioning tolerance).
- ``overshoot(run)``: the largest error of the opposite sign to e_i(0) after e_i first crosses zero
  [rad], i.e. how far the joint passes beyond the desired trajectory after the initial offset is
  taken up. 0 when e_i never changes sign.
- ``peak_torque(run)``: max_t |tau_i(t)| on the grid [N.m, or N for a prismatic joint].

Errors are in each joint's unit: rad for revolute joints, m for prismatic ones (the run's
``metadata["joint_units"]``; a run without it is taken as all revolute).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import joint_vector, units_text
from ..sim.run import Run

#: The paper's adjusting-time band, for revolute joints: +-0.02 deg [rad].
PAPER_BAND = float(np.deg2rad(0.02))
#: The adjusting-time band of prismatic joints: +-0.1 mm [m] (module docstring).
PRISMATIC_BAND = 1e-4


def joint_units(run: Run) -> list[str]:
    """Each joint's position unit, ``"rad"`` or ``"m"``, as the run records it (default rad)."""
    units = run.metadata.get("joint_units")
    if isinstance(units, list) and len(units) == run.dof:
        return [str(u) for u in units]
    return ["rad"] * run.dof


def settling_bands(units: list[str]) -> np.ndarray:
    """Per joint, the adjusting-time band in its unit: :data:`PAPER_BAND` [rad] for ``"rad"``,
    :data:`PRISMATIC_BAND` [m] for ``"m"``."""
    return np.array([PRISMATIC_BAND if u == "m" else PAPER_BAND for u in units])


def _trapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.trapezoid(y, t, axis=0)


def _mean_square(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The time average of ``y`` over ``t`` (trapezoids); of a run that stopped at its first
    sample (no time elapsed), that sample's value."""
    T = t[-1] - t[0]
    return _trapz(y, t) / T if T > 0 else y[0]


def rms(run: Run) -> np.ndarray:
    """RMS of each joint's error over the run, Eq. (41) [rad or m]."""
    return np.sqrt(_mean_square(run.e**2, run.t))


def rms_norm(run: Run) -> float:
    """RMS of the error norm ||e||, Eq. (42) [rad]."""
    return float(np.sqrt(_mean_square(np.sum(run.e**2, axis=1), run.t)))


def adjusting_time(run: Run, band: float | np.ndarray | None = None) -> np.ndarray:
    """Per joint, the time after which |e_i| stays within ``band`` to the end [s].

    ``band``: one number or one per joint, in each joint's unit [rad or m]; default
    :func:`settling_bands` of the run's joint units."""
    out = np.full(run.dof, np.nan)
    units = joint_units(run)
    band = (settling_bands(units) if band is None else
            joint_vector(band, run.joint_names, "settling band", units_text(units), lower=0.0))
    inside = np.abs(run.e) <= band
    for i in range(run.dof):
        outside = np.flatnonzero(~inside[:, i])
        if outside.size == 0:
            out[i] = run.t[0]
        elif outside[-1] + 1 < run.t.size:
            out[i] = run.t[outside[-1] + 1]
    return out


def overshoot(run: Run) -> np.ndarray:
    """Per joint, the largest error of sign opposite to e_i(0) after it first crosses 0
    [rad or m]."""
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
    """Per joint, max |tau_i| over the run [N.m or N]."""
    return np.max(np.abs(run.tau), axis=0)


#: How the table shows an adjusting time that does not exist (|e_i| leaves the band until the
#: end) and an overshoot of zero (e_i never crosses zero).
NEVER = "never"
NO_OVERSHOOT = "none"


@dataclass(frozen=True)
class Metrics:
    """All metrics of one run (SI: rad or m per joint, seconds, N.m or N)."""

    adjusting_time: np.ndarray
    overshoot: np.ndarray
    rms: np.ndarray
    rms_norm: float
    peak_torque: np.ndarray
    final_error: np.ndarray
    #: Each joint's position unit ("rad" or "m"); () means all revolute.
    units: tuple[str, ...] = ()
    #: The adjusting-time band of each joint [rad or m].
    band: np.ndarray | None = None

    def __repr__(self) -> str:
        """One line per quantity's values, each with its unit (SI, as the fields hold them)."""
        units = list(self.units) or ["rad"] * len(self.rms)
        efforts = ["N" if u == "m" else "N.m" for u in units]

        def vec(values: np.ndarray, unit: list[str]) -> str:
            text = [NEVER if not np.isfinite(x) else f"{x:.4g}" for x in np.asarray(values)]
            if len(set(unit)) == 1:
                return f"[{', '.join(text)}] {unit[0]}"
            return "[" + ", ".join(f"{x} {u}" for x, u in zip(text, unit)) + "]"

        norm = f"{self.rms_norm:.4g} {units[0] if len(set(units)) == 1 else 'rad and m'}"
        return (f"Metrics(rms={vec(self.rms, units)}, rms_norm={norm}, "
                f"adjusting_time={vec(self.adjusting_time, ['s'] * len(units))}, "
                f"overshoot={vec(self.overshoot, units)}, "
                f"peak_torque={vec(self.peak_torque, efforts)}, "
                f"final_error={vec(self.final_error, units)})")

    def table(self, joint_names: list[str]) -> str:
        """Per-joint text table in the units users read: deg for revolute joints, m for
        prismatic ones, torques in N.m and forces in N."""
        units = list(self.units) or ["rad"] * len(joint_names)
        w = max([5, *map(len, joint_names)]) + 2
        head = (
            f"{'joint':<{w}}{'adjust [s]':>11}{'overshoot':>16}{'RMS':>16}{'peak |tau|':>16}"
            f"{'final e':>17}"
        )
        rows = [head]
        for i, j in enumerate(joint_names):
            metre = units[i] == "m"
            pos = (lambda x: f"{x:.4g} m") if metre else (lambda x: f"{np.rad2deg(x):.4f} deg")
            eff = "N" if metre else "N.m"
            settle = self.adjusting_time[i]
            settle_text = f"{settle:.3f}" if np.isfinite(settle) else NEVER
            over = pos(self.overshoot[i]) if self.overshoot[i] > 0 else NO_OVERSHOOT
            rows.append(
                f"{j:<{w}}{settle_text:>11}{over:>16}"
                f"{pos(self.rms[i]):>16}{f'{self.peak_torque[i]:.3f} {eff}':>16}"
                f"{pos(self.final_error[i]):>17}"
            )
        if self.band is not None:
            bands = ", ".join(
                f"{b:g} m" if u == "m" else f"{np.rad2deg(b):g} deg"
                for u, b in sorted(set(zip(units, self.band.tolist())))
            )
            rows.append(f"adjust: time after which |e_i| stays within its band ({bands}); "
                        f"'{NEVER}': not within the run")
        if not np.all(self.overshoot > 0):
            rows.append(f"overshoot: largest error past zero; '{NO_OVERSHOOT}': e_i never "
                        "crossed zero")
        if all(u == "m" for u in units):
            rows.append(f"RMS of ||e||: {self.rms_norm:.4g} m")
        elif "m" in units:
            rows.append(f"RMS of ||e||: {self.rms_norm:.4g} (rad and m together)")
        else:
            rows.append(f"RMS of ||e||: {np.rad2deg(self.rms_norm):.4f} deg")
        return "\n".join(rows)


def evaluate(run: Run, band: float | np.ndarray | None = None) -> Metrics:
    """Every metric of ``run``; ``band`` as in :func:`adjusting_time` (default per joint unit)."""
    units = joint_units(run)
    bands = settling_bands(units) if band is None else np.broadcast_to(
        np.asarray(band, dtype=float), (run.dof,)).copy()
    return Metrics(
        adjusting_time=adjusting_time(run, bands),
        overshoot=overshoot(run),
        rms=rms(run),
        rms_norm=rms_norm(run),
        peak_torque=peak_torque(run),
        final_error=run.e[-1].copy(),
        units=tuple(units),
        band=bands,
    )


#: A joint has converged when the largest |e_i| over the last tenth of the run is at most this
#: share of the larger of |e_i(0)| and its settling band.
CONVERGED_SHARE = 0.1


def unconverged(run: Run, band: float | np.ndarray | None = None) -> list[str]:
    """Joints that did not converge, each as one line naming the joint and its figures.

    A joint has not converged when it never settles into its band (:func:`adjusting_time` is
    NaN) and the largest |e_i| over the last tenth of the run exceeds :data:`CONVERGED_SHARE`
    times max(|e_i(0)|, band_i): the error neither settled nor shrank tenfold.
    """
    if band is None:
        band = settling_bands(joint_units(run))
    band = np.broadcast_to(np.asarray(band, dtype=float), (run.dof,))
    settled = np.isfinite(adjusting_time(run, band))
    tail = run.t >= run.t[0] + 0.9 * run.duration
    late = np.max(np.abs(run.e[tail]), axis=0)
    start = np.maximum(np.abs(run.e[0]), band)
    units = joint_units(run)
    out = []
    for i, j in enumerate(run.joint_names):
        if not settled[i] and late[i] > CONVERGED_SHARE * start[i]:
            out.append(f"joint {j!r} did not converge: |e| reaches {late[i]:.3g} {units[i]} over "
                       f"the last {0.1 * run.duration:.3g} s (|e(0)| = {abs(run.e[0, i]):.3g} "
                       f"{units[i]}, band {band[i]:.3g} {units[i]})")
    return out
