"""A tight, guaranteed bound of each joint's feedforward torque (the model part of Eq. (15)).

For each joint i, :func:`tight_feedforward_bound` bounds from above

    F_i = max over t in [0, T] and q in the region of |tau_i(q, t)|,
    tau_i = M_i(q) q̈d(t) + C_i(q, q̇d(t)) q̇d(t) + G_i(q) + f_vi q̇di(t) [+ F_ci tanh(q̇di / v_s)]

(the region: every configuration, or the joint-limit box) and reports the best value found, with
the configuration and the time that reach it, so the bound's slack is visible.

How: a branch and bound over boxes of z = (phi, t) (phi the joint coordinates, as cumulative
angles along chains of parallel axes: :mod:`~boundtrack.analysis.spectrum`). Each box's upper
bound is the smallest of five guaranteed ones, and its lower bound a value the arm attains
(:mod:`~boundtrack.analysis.boxes`).

Before the search, every joint gets a sixth, global bound. Its parts come from
:func:`~boundtrack.analysis.boxes.moving_bounds`: at each time of a refined grid, the Fourier
modes of the inertial and Coriolis terms combined (so that they cancel where they do) and their
moduli summed, bounds of |tau_i - G_i| and of |tau_i| valid for every configuration, where the
joints' accelerations do not all peak at once. A joint whose torque is mostly gravity also gets
sup|G_i| over the region from gravity's lever, searched over the coordinates of the joints below
i alone (:func:`~boundtrack.analysis.levers.lever_sup`: the joints above only turn the lever, so
the region's dimensions above i drop out), plus the bound of |tau_i - G_i|; the sixth bound is
the smaller. A joint it already settles (within rtol of its best value) leaves the branch and
bound at once; for the others it caps the result.

For each joint the boxes with the largest upper bounds are split in half along the variable that
contributes most to the bound in use, a batch at a time; a box whose upper bound is within
``rtol`` of the best value is settled (its bound kept). A box where tau_i keeps its sign and the
gradient cannot vanish (|g_l| > sum_k H_lk w_k) holds its maximum on a face: dropped when a
neighbouring box holds that face (a maximum inside the region has zero gradient), else replaced
by the face on the region's boundary. A joint is done when no unsettled box is left: its bound is
then at most (1 + rtol) times a value attained. The bound is guaranteed whatever the budget
(``max_boxes``, ``time_limit``): when it runs out the largest open upper bound is reported
(``converged`` says so).

A joint still far from settled after a fifth of the time limit gets a seventh bound
(:func:`~boundtrack.analysis.partial.partial_bound`): its modes with three revolute coordinates
kept exact over their range and the others summed by their moduli, bounded by a branch and bound
of its own over boxes of those three and t. On the Panda's first joint, which has no gravity and
whose limits bind joints 2, 4 and 6, it brings the bound from 2.4 to 1.05-1.07 times the torque
attained, where the main search's boxes in seven dimensions stay near the first. A joint with a
lever gets the lever plus the partial sums of tau_i - G_i instead (gravity kept exact, where
the partial sums would take its modes in the coordinates not kept by their moduli): on the
Panda's last joint, whose torque is mostly the hand's weight, 1.19-1.23 times the torque
attained instead of 1.65 (the lever plus the sums of the modes' moduli).

For a joint whose torque is mostly gravity and whose search is still far from settled after a
fifth of the time limit, a second search over q alone runs in turns with it
(:class:`~boundtrack.analysis.gravity_search.GravitySearch`): per box of q, sup|G_i| (bounds 1,
3 and 5 on G_i alone) plus a bound of tau_i - G_i at every time; one dimension fewer and no
time, so it gets close faster where gravity dominates. Each joint's result is the smallest of
the bounds. Finally the best points are evaluated again by Pinocchio's ``rnea`` and polished by
a local search (L-BFGS-B over q and t).
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..control.trajectories import Trajectory
from ..errors import InputError
from ..model.dynamics import feedforward_many
from ..model.robot import Robot
from .boxes import ALL, LIMITS, Problem, halves, moving_bounds, region_box, rest_bound
from .gravity_search import GravitySearch
from .levers import lever_sup
from .partial import partial_bound
from .spectrum import UP

__all__ = ["ALL", "LIMITS", "TightBound", "feedforward_at", "region_box", "rest_bound",
           "tight_feedforward_bound"]

#: Relative gap between the bound and the best value found at which a joint is done.
RTOL = 0.02
#: Boxes evaluated in all at most (the bound stays guaranteed when the budget runs out).
MAX_BOXES = 3_000_000
#: Wall time allowed to the whole search [s], its last local searches included: the branch and
#: bound stops when its longest pass and those searches would not fit any more (the bound stays
#: guaranteed whenever it stops).
TIME_LIMIT = 60.0
#: Local searches from the best sampled points before the branch and bound (per joint).
STARTS = 8
#: Share of the time limit after which no more of those local searches start (the first round
#: always runs): a round takes 0.3 s on the UR5 and 1.2 s on the Panda, so all 8 would overrun
#: a limit of a few seconds several times over (with the default limit all 8 run on both).
START_SHARE = 0.25
#: Times on which the trajectory's drive is tabulated to draw half the sampled times from.
DRIVE_GRID = 4001
#: Boxes split per batch (2 x this many evaluated in one pass).
BATCH = 512
#: Seconds between local searches from the best box centres found meanwhile.
POLISH_EVERY = 2.0
#: Joints whose coefficient bound of |G_i| is above this share of that of |tau_i| also get the
#: search over q alone (:class:`~boundtrack.analysis.gravity_search.GravitySearch`), in turns
#: with the main one, when after GRAVITY_AFTER of the time limit their open bound is still
#: above (1 + GRAVITY_GAP) times their best value; they also get the lever bound first.
GRAVITY_SHARE = 0.25
GRAVITY_AFTER = 0.2
GRAVITY_GAP = 0.1
#: Joints whose bound is still above (1 + PARTIAL_GAP) times their best value after
#: PARTIAL_AFTER of the time limit get the partial sums' search
#: (:func:`~boundtrack.analysis.partial.partial_bound`, bound 7), the worst first, for at most
#: PARTIAL_SHARE of the time limit in all.
PARTIAL_AFTER = 0.2
PARTIAL_GAP = 0.1
PARTIAL_SHARE = 0.45
#: Share of the time limit given to gravity's lever over the joints below each joint (bound 6).
LEVER_SHARE = 0.05
#: The lever's own tolerance, as a share of the search's rtol (the rest's slack adds to it).
LEVER_RTOL = 0.1


@dataclass(frozen=True)
class TightBound:
    """Per joint: the certified bound of the feedforward torque [N.m or N], the best value found
    (attained at ``where_q`` [rad or m], ``where_t`` [s]) and how the search went."""

    bound: np.ndarray
    attained: np.ndarray
    where_q: np.ndarray
    where_t: np.ndarray
    converged: np.ndarray
    boxes: int
    seconds: float
    rtol: float
    region: str
    #: A bound of |tau_i| from the Fourier coefficients alone (the scale of the allowances).
    scale: np.ndarray
    #: False when the trajectory has no analytic jerk bound (its time steps use an estimate).
    time_guaranteed: bool = True

    def __repr__(self) -> str:
        """One line: the region, the bounds and best values per joint [N.m or N], the worst
        ratio, convergence and the search's size (not the arrays' reprs)."""
        def vec(x: np.ndarray) -> str:
            return "[" + ", ".join(f"{v:.4g}" for v in np.asarray(x, dtype=float)) + "]"

        ratio = self.ratio
        worst = int(np.argmax(ratio)) if ratio.size else 0
        done = ("all" if bool(np.all(self.converged)) else
                "not joints " + ", ".join(str(i + 1) for i in np.flatnonzero(~self.converged)))
        return (f"TightBound({self.region}, bound={vec(self.bound)}, "
                f"attained={vec(self.attained)} [N.m or N], worst ratio "
                f"{float(ratio[worst]) if ratio.size else float('nan'):.4g} (joint {worst + 1}), "
                f"converged: {done}, {self.boxes} boxes in {self.seconds:.3g} s)")

    @property
    def ratio(self) -> np.ndarray:
        """bound / attained per joint (1 = exact; inf when nothing above 0 was found)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.attained > 0, self.bound / self.attained,
                            np.where(self.bound > 0, np.inf, 1.0))


# --------------------------------------------------------------------------------------------
# branch and bound
# --------------------------------------------------------------------------------------------


def _monotone(zc: np.ndarray, zw: np.ndarray, rising: np.ndarray, lo: np.ndarray,
              hi: np.ndarray, periodic: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(drop, face) for boxes where |tau_i| strictly increases along some variable: the box's
    maximum lies on its face in that direction. If that face is inside the region (or on the
    seam of a whole turn) a neighbouring box holds it: the box is dropped (a maximum inside the
    region has zero derivative there, so it lies in no such box). Else the box is replaced by
    its face on the region's boundary (``face``: the variables to collapse, +1 / -1)."""
    # Splitting keeps every box that touches the boundary with its top >= hi exactly (see
    # _split), and a float top < hi means the exact top is below hi too: a neighbour holds it.
    inside_up = (zc + zw < hi) | periodic
    inside_down = (zc - zw > lo) | periodic
    drop = np.any(((rising > 0) & inside_up) | ((rising < 0) & inside_down), axis=1)
    face = np.where(drop[:, None], 0.0, rising)
    return drop, face


def _collapse(zc: np.ndarray, zw: np.ndarray, face: np.ndarray, lo: np.ndarray,
              hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boxes replaced by their faces on the region's boundary (zero width there)."""
    zc, zw = zc.copy(), zw.copy()
    up, down = face > 0, face < 0
    zc[up] = np.broadcast_to(hi, zc.shape)[up]
    zc[down] = np.broadcast_to(lo, zc.shape)[down]
    zw[up | down] = 0.0
    return zc, zw


def _evaluate(prob: Problem, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray,
              parent_upper: np.ndarray, target: np.ndarray | None = None
              ) -> tuple[np.ndarray, ...]:
    """Bound new boxes, drop those whose maximum lies in a neighbour, replace those whose
    maximum lies on the region's boundary by that face (bounded in turn). Returns the boxes
    kept (centres, half-widths, joints, upper bounds, split variables) and every box bounded
    (centres, joints, lower bounds), whose centres are attained values."""
    kept, seen = [], []
    while zc.shape[0]:  # each pass collapses at least one variable of the boxes it moves
        low, up, split, rising = prob.bounds(
            zc, zw, joint, None if target is None else target[joint])
        up = np.minimum(up, parent_upper)  # a box lies inside its parent
        seen.append((zc, joint, low))
        drop, face = _monotone(zc, zw, rising, prob.lo, prob.hi, prob.periodic)
        move = ~drop & np.any(face != 0, axis=1)
        keep = ~drop & ~move
        kept.append((zc[keep], zw[keep], joint[keep], up[keep], split[keep]))
        zc, zw = _collapse(zc[move], zw[move], face[move], prob.lo, prob.hi)
        joint, parent_upper = joint[move], up[move]
    k = [np.concatenate(p) for p in zip(*kept)]
    s = [np.concatenate(p) for p in zip(*seen)]
    return (*k, *s)


@dataclass
class _Search:
    """The state of the branch and bound: open boxes, per-joint best values and settled bounds."""

    zc: np.ndarray
    zw: np.ndarray
    joint: np.ndarray
    upper: np.ndarray
    split: np.ndarray
    best: np.ndarray
    best_z: np.ndarray
    settled: np.ndarray
    evaluated: int = 0

    def take(self, lower: np.ndarray, zc: np.ndarray, joint: np.ndarray) -> None:
        """Raise the best values with attained ones (the lower bounds of new boxes)."""
        self.evaluated += lower.size
        for j in np.unique(joint):
            sel = np.flatnonzero(joint == j)
            b = sel[np.argmax(lower[sel])]
            if lower[b] > self.best[j]:
                self.best[j], self.best_z[j] = lower[b], zc[b]

    def settle(self, rtol: float) -> None:
        """Close the open boxes whose upper bound is within rtol of their joint's best value."""
        done = self.upper <= self.best[self.joint] * (1.0 + rtol)
        if done.any():
            np.maximum.at(self.settled, self.joint[done], self.upper[done])
            self._keep(~done)

    def drop(self, joints: np.ndarray) -> None:
        """Remove the open boxes of the joints where ``joints`` (per joint, bool) is true."""
        self._keep(~joints[self.joint])

    def _keep(self, keep: np.ndarray) -> None:
        self.zc, self.zw, self.joint = self.zc[keep], self.zw[keep], self.joint[keep]
        self.upper, self.split = self.upper[keep], self.split[keep]

    def pop(self, count: int) -> tuple[np.ndarray, ...]:
        """Open boxes (removed): for each joint with open boxes, its count / joints boxes with
        the largest upper bounds, so that a joint whose bound converges slowly does not hold
        back the others."""
        joints = np.unique(self.joint)
        quota = max(1, count // max(joints.size, 1))
        pick = []
        for j in joints:
            sel = np.flatnonzero(self.joint == j)
            if sel.size > quota:
                sel = sel[np.argpartition(-self.upper[sel], quota - 1)[:quota]]
            pick.append(sel)
        pick = np.concatenate(pick)
        key = self.upper
        out = (self.zc[pick], self.zw[pick], self.joint[pick], self.upper[pick],
               self.split[pick])
        keep = np.ones(key.size, dtype=bool)
        keep[pick] = False
        self._keep(keep)
        return out

    def push(self, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray, upper: np.ndarray,
             split: np.ndarray) -> None:
        self.zc, self.zw = np.vstack((self.zc, zc)), np.vstack((self.zw, zw))
        self.joint = np.concatenate((self.joint, joint))
        self.upper = np.concatenate((self.upper, upper))
        self.split = np.concatenate((self.split, split))

    def open_max(self, n: int) -> np.ndarray:
        out = np.full(n, -np.inf)
        if self.upper.size:
            np.maximum.at(out, self.joint, self.upper)
        return out


# --------------------------------------------------------------------------------------------
# attained values, and the search
# --------------------------------------------------------------------------------------------


def _lever_rest(prob: Problem, rtol: float, time_limit: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, >= F_i (module doc, bound 6): the modes' sums of |tau_i|
    (:func:`~boundtrack.analysis.boxes.moving_bounds`) or, for the joints whose torque is
    mostly gravity, sup|G_i| over the region from its lever (:func:`~boundtrack.analysis.
    levers.lever_sup`, over the coordinates below i alone, to LEVER_RTOL rtol) plus those of
    |tau_i - G_i|, whichever is smaller; ``time_limit`` [s] shared by the levers. Also the
    levers' bounds of sup|G_i| (inf for the other joints)."""
    n = prob.n
    rest, whole = moving_bounds(prob)
    grav = np.full(n, np.inf)
    heavy = np.flatnonzero(prob.curv.Gsup > GRAVITY_SHARE * prob.scale)
    # fewest coordinates below first: the time a joint leaves goes to the next ones
    heavy = sorted(heavy, key=lambda i: prob.levers.below(int(i)).size)
    end = _time.perf_counter() + time_limit
    for k, i in enumerate(heavy):
        share = max(0.0, end - _time.perf_counter()) / (len(heavy) - k)
        grav[i], _ = lever_sup(prob.levers, int(i), prob.lo[:n], prob.hi[:n],
                               rtol=LEVER_RTOL * rtol, time_limit=share)
    return np.minimum((grav + rest) * UP, whole), grav


def _split(prob: Problem, s: _Search, batch: int, rtol: float) -> None:
    """One pass: the open boxes with the largest upper bounds split in half, the halves
    evaluated and kept (up to 1/16 of the open boxes a batch: each pass copies them all once; at
    most 16 batches, ~1 s of work past the time limit)."""
    pc, pw, pj, pu, pk = s.pop(min(max(batch, s.upper.size // 16), 16 * batch))
    cc, cw = halves(pc, pw, pk)
    cc, cw, cj, up, split, seen_z, seen_j, seen_low = _evaluate(
        prob, cc, cw, np.repeat(pj, 2), np.repeat(pu, 2), s.best * (1.0 + rtol))
    s.take(seen_low, seen_z, seen_j)
    s.push(cc, cw, cj, up, split)


def _leave(s: _Search, outer: np.ndarray, done: np.ndarray, rtol: float) -> np.ndarray:
    """The joints the bound ``outer`` settles (within rtol of their best value); those not
    ``done`` yet leave the main search."""
    settled = outer <= s.best * (1.0 + rtol)
    s.drop(settled & ~done)
    return settled


def _partial_sums(prob: Problem, s: _Search, gs: GravitySearch, outer: np.ndarray,
                  grav: np.ndarray, done: np.ndarray, rtol: float,
                  progress: Callable[[float, float], None] | None, start: float, budget: float
                  ) -> np.ndarray:
    """Bound 7 per joint (inf where it did not run): the partial sums' search for the joints
    whose bound is still above (1 + PARTIAL_GAP) times their best value, the worst first,
    each stopped at rtol of it or when ``budget`` [s] is spent. A joint with a lever (its
    bound of sup|G_i| in ``grav`` finite) gets the lever plus the partial sums of
    |tau_i - G_i|: gravity stays exact, where partial sums would take its modes in the
    coordinates not kept by their moduli."""
    n = prob.n
    out = np.full(n, np.inf)
    end = _time.perf_counter() + budget
    bound = _bound_so_far(s, gs, outer, done)
    ratio = bound / np.maximum(s.best, 1e-300)
    shown = [_time.perf_counter()]
    for i in np.argsort(ratio)[::-1]:
        left = end - _time.perf_counter()
        if ratio[i] <= 1.0 + PARTIAL_GAP or left < 1.0:
            break

        # with a lever: the partial sums bound the rest, and the lever is added to them
        lever = float(grav[i]) if np.isfinite(grav[i]) else 0.0

        def total(part: float, lever: float = lever) -> float:
            """Joint i's bound from the partial sums' (of tau_i, or of its rest)."""
            return (lever + part) * UP if lever else part

        def tick(value: float, i: int = int(i), total: Callable[[float], float] = total
                 ) -> None:
            if _time.perf_counter() - shown[0] >= 0.5:
                now = bound.copy()
                now[i] = min(now[i], total(value))
                _report(progress, start, now, s.best)
                shown[0] = _time.perf_counter()

        part, _ = partial_bound(prob, int(i), max(float(s.best[i]) - lever, 0.0), rtol=rtol,
                                time_limit=left, t_peak=float(s.best_z[i, n]),
                                ceiling=float(bound[i]) - lever, gravity=not lever,
                                tick=tick)
        out[i] = total(part)
        bound[i] = min(bound[i], out[i])
    return out


def feedforward_at(robot: Robot, trajectory: Trajectory, z: np.ndarray, coulomb: bool = False
                   ) -> np.ndarray:
    """The feedforward torques (B, n) by Pinocchio's RNEA at the points z (B, n + 1) =
    (joint coordinates [rad or m], time [s])."""
    z = np.atleast_2d(np.asarray(z, dtype=float))
    n = robot.nv
    _, v, a = trajectory.evaluate_many(z[:, n])
    return feedforward_many(robot, robot.configuration(z[:, :n]), v, a, coulomb=coulomb)


def _value_and_gradient(robot: Robot, trajectory: Trajectory, coulomb: bool, joint: int,
                        data: pin.Data, z: np.ndarray) -> tuple[float, np.ndarray]:
    """feedforward_joint at z = (joint coordinates, time) and its gradient in z: Pinocchio's
    RNEA derivatives in q, and d tau / dt = dtau/dv q̈d + M jerk (+ friction) in t (central
    differences in t when the trajectory gives no jerk)."""
    n, i = robot.nv, joint
    _, v, a = trajectory.evaluate(float(z[n]))
    q = robot.configuration(z[None, :n])[0]
    pin.computeRNEADerivatives(robot.model, data, q, v, a)
    grad = np.empty(n + 1)
    grad[:n] = data.dtau_dq[i]
    value = float(data.tau[i]) + float(robot.friction[i]) * v[i]
    jerk = trajectory.jerk_many(np.array([float(z[n])]))
    if jerk is not None:
        row = np.concatenate((data.M[:i, i], data.M[i, i:]))
        grad[n] = data.dtau_dv[i] @ a + row @ jerk[0] + float(robot.friction[i]) * a[i]
    if coulomb and robot.has_coulomb:
        vs, fc = robot.coulomb_velocity, float(robot.coulomb[i])
        value += fc * np.tanh(v[i] / vs)
        if jerk is not None:
            grad[n] += fc / vs * a[i] * (1.0 - np.tanh(v[i] / vs) ** 2)  # sech^2, no overflow
    if jerk is None:
        dt = 1e-6
        up = feedforward_at(robot, trajectory, np.append(z[:n], z[n] + dt)[None], coulomb)
        down = feedforward_at(robot, trajectory, np.append(z[:n], z[n] - dt)[None], coulomb)
        grad[n] = (up[0, i] - down[0, i]) / (2 * dt)
    return value, grad


def _polish(robot: Robot, trajectory: Trajectory, lo: np.ndarray, hi: np.ndarray,
            coulomb: bool, joint: int, start: np.ndarray, iterations: int = 200
            ) -> tuple[float, np.ndarray]:
    """Local maximization of |feedforward_joint| over (q, t) in the region from ``start``
    (L-BFGS-B on Pinocchio's derivatives); returns the value Pinocchio's RNEA gives at the
    point found."""
    from scipy.optimize import minimize

    data = robot.model.createData()

    def negative(z: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = _value_and_gradient(robot, trajectory, coulomb, joint, data, z)
        sign = 1.0 if value >= 0 else -1.0
        return -sign * value, -sign * grad

    res = minimize(negative, np.clip(start, lo, hi), method="L-BFGS-B", jac=True,
                   bounds=list(zip(lo, hi)), options={"maxiter": iterations})
    z = np.clip(res.x, lo, hi)
    return abs(float(feedforward_at(robot, trajectory, z[None], coulomb)[0, joint])), z


def _best_points(robot: Robot, trajectory: Trajectory, lo: np.ndarray, hi: np.ndarray,
                 coulomb: bool, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per joint i, |feedforward_i| by Pinocchio at ``points[i]``, raised by a local search
    from there: (values, points)."""
    n = robot.nv
    tau = feedforward_at(robot, trajectory, points, coulomb)
    values, where = np.abs(tau[np.arange(n), np.arange(n)]), points.copy()
    for i in range(n):
        value, z = _polish(robot, trajectory, lo, hi, coulomb, i, points[i])
        if value > values[i]:
            values[i], where[i] = value, z
    return values, where


def _start(prob: Problem, coulomb: bool, samples: int, seed: int, starts: int = STARTS,
           until: float = np.inf) -> tuple[np.ndarray, np.ndarray, float]:
    """Per joint, the best value found from ``samples`` random points of the region (and of
    time) by local searches from the ``starts`` best of them for that joint, none started after
    ``until`` (``time.perf_counter()``) but the first: (values, points, and the seconds one
    round of local searches took on average). Half the points take their times where the
    trajectory drives the arm hardest (density in proportion to sum |q̈d| + (sum |q̇d|)^2 on a
    grid), where the inertial part of a torque peaks: on the Panda's joint 5 this found 3.211
    N.m, against 3.163 from times drawn uniformly over a run whose accelerations come in its
    first second."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(prob.lo, prob.hi, size=(samples, prob.lo.size))
    n = prob.n
    grid = np.linspace(prob.lo[n], prob.hi[n], DRIVE_GRID)
    _, v, a = prob.trajectory.evaluate_many(grid)
    drive = np.abs(a).sum(axis=1) + np.abs(v).sum(axis=1) ** 2
    if np.all(np.isfinite(drive)) and drive.sum() > 0:
        half, step = samples // 2, grid[1] - grid[0]
        t = rng.choice(grid, size=half, p=drive / drive.sum()) + rng.uniform(-step, step,
                                                                              half) / 2
        z[:half, n] = np.clip(t, prob.lo[n], prob.hi[n])
    tau = np.abs(feedforward_at(prob.robot, prob.trajectory, z, coulomb))
    order = np.argsort(tau, axis=0)[::-1]
    values, where = np.zeros(prob.n), np.zeros((prob.n, prob.lo.size))
    began, rounds = _time.perf_counter(), 0
    for k in range(min(starts, samples)):
        if k and _time.perf_counter() > until:
            break
        v, w = _best_points(prob.robot, prob.trajectory, prob.lo, prob.hi, coulomb,
                            z[order[k]])
        better = v > values
        values[better], where[better] = v[better], w[better]
        rounds += 1
    return values, where, (_time.perf_counter() - began) / max(rounds, 1)


def _polish_best(prob: Problem, coulomb: bool, s: _Search, polished: np.ndarray) -> None:
    """A local search from each joint's best box centre that has risen since the last one
    (``polished``, updated): a higher best value settles more boxes."""
    for i in np.flatnonzero(s.best > polished):
        value, z = _polish(prob.robot, prob.trajectory, prob.lo, prob.hi, coulomb, int(i),
                           prob.to_q(s.best_z[i]))
        if value > s.best[i]:
            s.best[i], s.best_z[i] = value, prob.to_phi(z)
        polished[i] = s.best[i]


def _initial_boxes(prob: Problem, pieces: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint, the region cut into ``pieces`` time slices; the coordinates its torque does
    not depend on held at the middle of their range (zero width)."""
    n, lo, hi = prob.n, prob.lo, prob.hi
    mid = 0.5 * (lo + hi)
    wid = np.maximum(hi - mid, mid - lo) * (1 + 1e-15) + 1e-300
    edges = np.linspace(lo[n], hi[n], pieces + 1)
    zc, zw, joint = [], [], []
    for i in range(n):
        w = wid.copy()
        w[:n][~prob.rel[i]] = 0.0
        for k in range(pieces):
            c2, w2 = mid.copy(), w.copy()
            c2[n] = 0.5 * (edges[k] + edges[k + 1])
            w2[n] = max(edges[k + 1] - c2[n], c2[n] - edges[k]) * (1 + 1e-15) + 1e-300
            zc.append(c2)
            zw.append(w2)
            joint.append(i)
    return np.array(zc), np.array(zw), np.array(joint, dtype=int)


def _first_search(prob: Problem, best: np.ndarray, best_z: np.ndarray, rtol: float) -> _Search:
    """The search's start: the first boxes (:func:`_initial_boxes`, time slices of 0.5 s)
    bounded, the best values raised by their centres, the boxes within rtol settled."""
    zc, zw, joint = _initial_boxes(prob, max(1, int(np.ceil(prob.duration / 0.5))))
    zc, zw, joint, up, split, seen_z, seen_j, seen_low = _evaluate(
        prob, zc, zw, joint, np.full(joint.size, np.inf))
    s = _Search(zc=zc, zw=zw, joint=joint, upper=up, split=split, best=best.copy(),
                best_z=best_z.copy(), settled=np.full(prob.n, -np.inf))
    s.take(seen_low, seen_z, seen_j)
    s.settle(rtol)
    return s


def _check(robot: Robot, trajectory: Trajectory, duration: float, rtol: float) -> None:
    """Refuse a trajectory of another size, a duration that is not a positive number of
    seconds and an rtol outside (0, 1), naming the fix."""
    if trajectory.dof != robot.nv:
        raise InputError(f"the trajectory has {trajectory.dof} joints, {robot.name} has "
                         f"{robot.nv}: give one value per joint")
    if not (np.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (0.0 < rtol < 1.0):
        raise InputError(f"rtol must be a fraction in (0, 1), got {rtol!r}")


def _bound_so_far(s: _Search, gs: GravitySearch, outer: np.ndarray, done: np.ndarray
                  ) -> np.ndarray:
    """Per joint, the smallest bound held: the main search's (unless the joint left it,
    ``done``), the search over q alone and the lever plus the rest (``outer``); never below the
    best value."""
    main = np.maximum(np.maximum(s.settled, s.open_max(s.best.size)), s.best) * UP
    bound = np.minimum(np.where(done, np.inf, main), np.maximum(gs.result(), s.best) * UP)
    return np.minimum(bound, np.maximum(outer, s.best) * UP)


def tight_feedforward_bound(
    robot: Robot,
    trajectory: Trajectory,
    duration: float,
    *,
    within_limits: bool = False,
    coulomb: bool = False,
    rtol: float = RTOL,
    max_boxes: int = MAX_BOXES,
    time_limit: float = TIME_LIMIT,
    batch: int = BATCH,
    samples: int = 16384,
    seed: int = 0,
    progress: Callable[[float, float], None] | None = None,
) -> TightBound:
    """Per joint, a guaranteed and tight bound of |M_i q̈d + C_i(q, q̇d) q̇d + G_i + f_vi q̇di|
    (+ F_ci tanh(q̇di / v_s) with ``coulomb``) over t in [0, ``duration``] [s] and q in the
    region (every configuration, or ``within_limits`` the joint-limit box) [N.m or N], with the
    best value found and where (module doc). ``rtol``: the relative gap at which a joint is
    done; ``max_boxes`` and ``time_limit`` [s]: the budget, the whole call's wall time (the
    bound stays guaranteed when it runs out, only less tight). ``progress``, when given, is
    called every half second with the seconds spent and the largest ratio of a joint's bound so
    far to its best value, and once when the search ends (a search that ends at once reports
    too)."""
    _check(robot, trajectory, duration, rtol)
    start = _time.perf_counter()
    prob = Problem(robot, trajectory, duration, within_limits, coulomb)
    n = prob.n
    # finish: kept for the end, one more round of local searches (_best_points), as _start's
    # each took
    best, best_q, finish = _start(prob, coulomb, samples, seed, STARTS,
                                  until=start + START_SHARE * time_limit)
    s = _first_search(prob, best, prob.to_phi(best_q), rtol)
    polished = s.best.copy()
    next_polish = _time.perf_counter() + POLISH_EVERY
    next_report = _time.perf_counter()
    # gravity's lever plus the rest: joints it settles leave the branch and bound at once
    outer, grav = _lever_rest(prob, rtol, LEVER_SHARE * time_limit)
    done = _leave(s, outer, np.zeros(n, dtype=bool), rtol)
    heavy = prob.curv.Gsup > GRAVITY_SHARE * prob.scale  # joints whose torque is mostly gravity
    gs = GravitySearch(prob)
    longest = 0.0  # [s] the longest pass so far: the next one may take as long
    partial: np.ndarray | None = None  # bound 7, once it has run
    # the last local searches get half as long again as a round took on average: their time
    # varies with the machine's load (the Panda's limit of 60 s was overrun by 16 ms)
    while (s.upper.size and s.evaluated < max_boxes
           and _time.perf_counter() - start + longest + 1.5 * finish < time_limit):
        pass_began = _time.perf_counter()
        if partial is None and pass_began - start > PARTIAL_AFTER * time_limit:
            partial = _partial_sums(prob, s, gs, outer, grav, done, rtol, progress, start,
                                    min(PARTIAL_SHARE * time_limit,
                                        time_limit - (pass_began - start) - longest
                                        - 1.5 * finish))
            outer = np.minimum(outer, partial)
            done |= _leave(s, outer, done, rtol)
            continue
        if pass_began - start > GRAVITY_AFTER * time_limit:
            # joints still far from settled get the search over q alone, one step a pass
            gs.turn(heavy & (s.open_max(n) > (1.0 + GRAVITY_GAP) * s.best), s.best, rtol, batch)
        _split(prob, s, batch, rtol)
        if _time.perf_counter() > next_polish:
            _polish_best(prob, coulomb, s, polished)
            next_polish = _time.perf_counter() + POLISH_EVERY
        s.settle(rtol)
        if progress is not None and _time.perf_counter() > next_report:
            _report(progress, start, _bound_so_far(s, gs, outer, done), s.best)
            next_report = _time.perf_counter() + 0.5
        longest = max(longest, _time.perf_counter() - pass_began)
    bound = _bound_so_far(s, gs, outer, done)
    _report(progress, start, bound, s.best)
    return _result(prob, s, bound, coulomb, rtol, within_limits, start)


def _result(prob: Problem, s: _Search, bound: np.ndarray, coulomb: bool, rtol: float,
            within_limits: bool, start: float) -> TightBound:
    """The search's outcome: ``bound`` per joint, the best points evaluated again by Pinocchio
    and polished (:func:`_best_points`), and how the search went."""
    n = prob.n
    attained, where = _best_points(prob.robot, prob.trajectory, prob.lo, prob.hi, coulomb,
                                   prob.to_q(s.best_z))
    return TightBound(
        bound=bound, attained=attained, where_q=where[:, :n], where_t=where[:, n],
        converged=~np.isfinite(s.open_max(n)) | (bound <= attained * (1 + rtol)),
        boxes=int(s.evaluated), seconds=_time.perf_counter() - start, rtol=rtol,
        region=LIMITS if within_limits else ALL, scale=prob.scale,
        time_guaranteed=prob.time_guaranteed,
    )


def _report(progress: Callable[[float, float], None] | None, start: float, bound: np.ndarray,
            best: np.ndarray) -> None:
    """Tell ``progress`` the seconds since ``start`` and the worst bound / best value."""
    if progress is not None:
        progress(_time.perf_counter() - start, float(np.max(bound / np.maximum(best, 1e-300))))
