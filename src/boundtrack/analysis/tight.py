"""A tight, guaranteed bound of each joint's feedforward torque (the model part of Eq. (15)).

For each joint i, :func:`tight_feedforward_bound` bounds from above

    F_i = max over t in [0, T] and q in the region of |tau_i(q, t)|,
    tau_i = M_i(q) q̈d(t) + C_i(q, q̇d(t)) q̇d(t) + G_i(q) + f_vi q̇di(t) [+ F_ci tanh(q̇di / v_s)]

(the region: every configuration, or the joint-limit box) and reports the best value found, with
the configuration and the time that reach it, so the bound's slack is visible.

How: a branch and bound over boxes of z = (phi, t) (phi the joint coordinates, as cumulative
angles along chains of parallel axes: :mod:`~boundtrack.analysis.spectrum`). Each box's upper
bound is the smallest of five, all guaranteed:

1. *Taylor's theorem* about the box's centre c (half-widths w):
   |tau_i(c + d)| <= |tau_i(c)| + sum_l |g_l| w_l + 1/2 sum_lk H_lk w_l w_k, with tau_i(c) and
   its gradient g from Pinocchio (``computeRNEADerivatives``: dtau/dq, dtau/dv and M, so
   d tau / dt = dtau/dv q̈d + M jerk + f_v q̈d) and H_lk >= |d^2 tau_i / dz_l dz_k| over the box:
   in the joint coordinates from the Fourier coefficients of G and M
   (:class:`~boundtrack.analysis.spectrum.Spectrum`, over the box where the modes' cancellations
   count, else everywhere), in time from the trajectory's derivatives over the time interval
   (:meth:`~boundtrack.control.trajectories.Trajectory.derivative_bounds`: q̈d, jerk, snap) and
   the coefficients' sums. Second order: it is what closes the gap near a maximum.
2. *The coefficient bound*: sup |G_i| + sum_j sup |M_ij| |q̈dj| + sum_jk sup |Gamma_ijk|
   |q̇dj| |q̇dk| + f_vi |q̇di| (+ F_ci), each sup a sum of coefficients' moduli, the trajectory's
   over the time interval. Over whole turns the phases are free and it is close to the maximum.
3. *Gravity from the lever*: sup |G_i| over the box from the first moment of mass joint i
   carries, as a ball summed from the leaves up (each joint turns the whole moment below it
   once; the method of :mod:`~boundtrack.analysis.gravity_box`, vectorized over boxes), plus a
   bound of the rest tau_i - G_i: its coefficient bound, or its value at the centre plus the
   coefficient sums of its slopes times the widths (:meth:`_Problem.moving_part`), whichever is
   smaller. First order, tight for wide boxes of the joint-limit box.
4. *The Fourier disc*: the modes of G_i + M_i q̈d(tc) turned by the box's centre, each within the
   disc that holds the arc its phase sweeps (:meth:`~boundtrack.analysis.spectrum.Spectrum.disc`).
   Its cost per box grows with the number of modes, so it is evaluated only for joints with at
   most :data:`DISC_MODES` of them (a 7-joint arm without parallel axes has thousands).
5. *Third order with the Hessian*: Taylor's theorem to second order about the centre with the
   exact gradient and the Hessian there (finite differences of Pinocchio's gradients, their
   error bounded: :meth:`_Problem.hessians`), the remainder from the Fourier sums of third
   derivatives (``T3``), and the time as in 1 (:meth:`_Problem.cubic`). It keeps the Hessian's
   sign, so near a maximum its only slack is third order in the widths, where bound 1 has
   |H| w^2 / 2.

For a joint whose torque is mostly gravity and whose search is still far from settled after a
fifth of the time limit, a second search over q alone runs in turns with it
(:class:`_GravitySearch`): per box of q, sup|G_i| (bounds 1, 3 and 5 on G_i alone) plus a
bound of tau_i - G_i at every time (the inertial term's maximum on a time grid at the box's
centre, plus first-order terms); one dimension fewer and no time, so it gets close faster where
gravity dominates. Each joint's result is the smaller of the two bounds.

Before the search, each joint whose torque is mostly gravity gets a sixth, global bound:
sup|G_i| over the region from gravity's lever, searched over the coordinates of the joints below
i alone (:func:`~boundtrack.analysis.levers.lever_sup`: the joints above only turn the lever,
so the region's dimensions above i drop out), plus :func:`rest_bound` of |tau_i - G_i| (the
coefficient sums on a time grid, where the joints' accelerations do not all peak at once). A
joint it already settles (within rtol of its best value) leaves the branch and bound at once;
for the others it caps the result.

The lower bound of a box is |tau_i(c)|, a value the arm attains. For each joint the boxes with
the largest upper bounds are split in half along the variable that contributes most to the bound
in use, a batch at a time; a box whose upper bound is within ``rtol`` of the best value is
settled (its bound kept). A box where tau_i keeps its sign and the gradient cannot vanish
(|g_l| > sum_k H_lk w_k) holds its maximum on a face: dropped when a neighbouring box holds that
face (a maximum inside the region has zero gradient), else replaced by the face on the region's
boundary. A joint is done when no unsettled box is left: its bound is then at most (1 + rtol)
times a value attained. The bound is guaranteed whatever the budget (``max_boxes``,
``time_limit``): when it runs out the largest open upper bound is reported (``converged`` says
so). Finally the best points are evaluated again by Pinocchio's ``rnea`` and polished by a local
search (L-BFGS-B over q and t).

Structure used: joint i's torque does not depend on joints on other branches of the tree, nor on
the root joints that turn about the gravity axis through their own origins (a vertical first
joint: the torques do not change when the whole arm turns about the vertical), nor, beyond a
chain of parallel axes, on the angles of that chain other than their sum; those coordinates are
held fixed (the Fourier coefficients confirm it, and any dependence left, below 1e-13 of the
torque's scale, is added to the bound). A revolute joint's region is a whole turn (its torque is
2 pi periodic) unless the joint-limit box is asked for; a prismatic joint's is its stroke.

Rounding, outward. The combinations above are evaluated in IEEE double precision with rounding to
nearest; each bound is a sum and product of fewer than 60 non-negative terms, each rounding by
at most u = 2^-53 relative, so multiplying it by 1 + 1e-13 (> 1 + 60u) makes it an upper bound
of its exact value. Pinocchio's values and derivatives and the Fourier coefficients (an FFT of
Pinocchio samples) carry floating-point errors of order n u times the magnitude of the terms
summed; every value and derivative is widened by 1e-10 times a bound of that magnitude (the
coefficient bound of |tau_i| over the whole run, :attr:`TightBound.scale`), several orders above
those errors. NumPy is used instead of an arbitrary-precision ball library: python-flint 0.6
(arb balls) installs here from its wheel and costs about 0.07 us per ball operation from Python,
but an RNEA with derivatives in 7 joints takes thousands of them plus the interpreter's work
(~1 ms a box), against ~5 us for Pinocchio's ``computeRNEADerivatives`` and vector operations on
whole batches of boxes; the search visits hundreds of thousands of boxes on a 6-joint arm.
"""


from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..control.trajectories import Trajectory
from ..errors import InputError
from ..model.dynamics import feedforward_friction
from ..model.robot import Robot
from .chain import Chain, chain, parallel
from .levers import Levers, lever_sup
from .spectrum import TURN, UP, Spectrum, parallel_map

#: Relative gap between the bound and the best value found at which a joint is done.
RTOL = 0.02
#: Boxes evaluated in all at most (the bound stays guaranteed when the budget runs out).
MAX_BOXES = 3_000_000
#: Wall time allowed to the branch and bound [s] (the bound stays guaranteed beyond it).
TIME_LIMIT = 60.0
#: Boxes split per batch (2 x this many evaluated in one pass).
BATCH = 512
#: Seconds between local searches from the best box centres found meanwhile.
POLISH_EVERY = 2.0
#: Joints whose coefficient bound of |G_i| is above this share of that of |tau_i| also get the
#: search over q alone (:class:`_GravitySearch`), in turns with the main one, when after
#: GRAVITY_AFTER of the time limit their open bound is still above (1 + GRAVITY_GAP) times
#: their best value.
GRAVITY_SHARE = 0.25
GRAVITY_AFTER = 0.2
GRAVITY_GAP = 0.1
#: Points of the time grid on which that search takes the inertial term's maximum.
TIME_GRID = 1001
#: Share of the time limit given to gravity's lever over the joints below each joint (bound 6).
LEVER_SHARE = 0.05
#: The lever's own tolerance, as a share of the search's rtol (the rest's slack adds to it).
LEVER_RTOL = 0.1
#: Points of the time grid on which bound 6 takes the maximum of the coefficient sums.
REST_GRID = 4001
#: Relative allowance for Pinocchio's and the FFT's floating-point errors (module doc).
ALLOWANCE = 1e-10
#: Step of the finite differences of Pinocchio's gradients that give the Hessian at a box's
#: centre [rad or m] (2^-17: exact in binary; see :meth:`_Problem.hessians` for its error).
FD_STEP = 2.0**-17
#: The Fourier disc is evaluated for the joints with at most this many modes (its cost per box
#: grows with them: thousands on a 7-joint arm without parallel axes, where it is left out).
DISC_MODES = 256

ALL = "all configurations"
LIMITS = "the joint-limit box (q inside the position limits)"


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

    @property
    def ratio(self) -> np.ndarray:
        """bound / attained per joint (1 = exact; inf when nothing above 0 was found)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.attained > 0, self.bound / self.attained,
                            np.where(self.bound > 0, np.inf, 1.0))


def region_box(robot: Robot, within_limits: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The joint coordinates certified [rad or m]: a whole turn for each revolute joint (or,
    ``within_limits``, its position limits unless they span a whole turn) and the stroke of
    each prismatic joint."""
    rev = robot.revolute
    lo, hi = np.asarray(robot.lower, float).copy(), np.asarray(robot.upper, float).copy()
    turn = rev & (~np.asarray(within_limits, bool) | robot.full_circle
                  | ~np.isfinite(lo) | ~np.isfinite(hi))
    lo[turn], hi[turn] = -TURN, TURN
    bad = [robot.joint_names[i] for i in range(robot.nv)
           if not (np.isfinite(lo[i]) and np.isfinite(hi[i]) and lo[i] <= hi[i])]
    if bad:
        raise InputError(
            f"{robot.name}: joint(s) {', '.join(bad)} have no finite position range [m]; give "
            "prismatic joints <limit lower=... upper=...> (their stroke enters the bound)"
        )
    return lo, hi


def free_joints(ch: Chain) -> set[int]:
    """Joint ids whose angle no torque depends on: revolute joints from the root down whose
    axes lie on one line along gravity (each turns about the vertical through its own origin,
    and so do all its ancestors, so no body's velocity, acceleration or gravity in its own frame
    depends on those angles)."""
    model = ch.model
    g = np.asarray(model.gravity.linear, dtype=float)
    if not np.linalg.norm(g) > 0:
        return set()
    down = g / np.linalg.norm(g)
    free: set[int] = set()
    for j in range(1, ch.njoints):
        p = int(model.parents[j])
        if not ch.revolute[j] or (p != 0 and p not in free):
            continue
        d = ch.direction_in(j, 0)
        if d is None or not parallel(d, down):
            continue
        t = np.array(model.jointPlacements[j].translation, dtype=float)
        if p != 0 and np.linalg.norm(np.cross(ch.axes[p], t)) > 1e-12:
            continue  # the origin must lie on the parent's axis line
        free.add(j)
    return free


def relevant(ch: Chain) -> np.ndarray:
    """(nv, nv) bool: [i, k] when joint i's torque may depend on joint k's coordinate."""
    n = len(ch.idx)
    out = np.zeros((n, n), dtype=bool)
    free = free_joints(ch)
    for i in ch.idx:
        for k in ch.idx:
            on_path = k in ch.ancestors[i] or i in ch.ancestors[k]
            out[ch.idx[i], ch.idx[k]] = on_path and k not in free
    return out


# --------------------------------------------------------------------------------------------
# one box: Taylor's bound
# --------------------------------------------------------------------------------------------


class _Problem:
    """One arm, trajectory and region: values and gradients at box centres (Pinocchio) and
    the Taylor bound of each box (module doc)."""

    def __init__(self, robot: Robot, trajectory: Trajectory, duration: float,
                 within_limits: bool, coulomb: bool) -> None:
        self.robot, self.trajectory, self.duration = robot, trajectory, float(duration)
        n = self.n = robot.nv
        self.ch = chain(robot)
        qlo, qhi = region_box(robot, within_limits)
        self.lo, self.hi = np.append(qlo, 0.0), np.append(qhi, self.duration)
        whole = robot.revolute & (qlo == -TURN) & (qhi == TURN)
        self.periodic = np.append(whole, False)
        self.T = parallel_map(self.ch, whole)
        self.Tinv = np.rint(np.linalg.inv(self.T)).astype(int)
        tb = trajectory.bounds(self.duration)
        self.time_guaranteed = bool(tb.jerk_guaranteed)
        self.global_sups = (tb.qd_abs, tb.qdd_abs, tb.jerk)
        vary_q = relevant(self.ch).any(axis=0)
        vary = np.array([bool(np.any(vary_q[self.T[m] != 0])) for m in range(n)])
        self.curv = Spectrum(robot, qlo, qhi, vary, self.T, tb.qd_abs, tb.qdd_abs)
        self.rel = self.curv.relevant
        probe = np.array([0.0])
        self.second_order_t = (trajectory.derivative_bounds(probe, probe) is not None
                               and trajectory.jerk_many(probe) is not None)
        self.fv = np.asarray(robot.friction, dtype=float)
        self.fc = (np.asarray(robot.coulomb, dtype=float) if coulomb and robot.has_coulomb
                   else np.zeros(n))
        self.coulomb = bool(np.any(self.fc))
        c = self.curv
        vd, ad, _ = self.global_sups
        self.scale = (c.Gsup + c.Mabs @ ad + np.einsum("ijk,j,k->i", c.Gabs, vd, vd)
                      + self.fv * vd + self.fc)
        self.eps = ALLOWANCE * (self.scale + 1e-300) + c.leak
        self.model, self.data = robot.model, robot.model.createData()
        self.levers = Levers(self.ch, robot)
        self.absTinv = np.abs(self.Tinv)
        modes = self.curv.modes
        self.disc_joints = np.array([m[0].shape[0] <= DISC_MODES for m in modes] if modes
                                    else [False] * n)

    def points(self, zc: np.ndarray, joint: np.ndarray, v: np.ndarray, a: np.ndarray,
               jerk: np.ndarray | None, gravity: bool = False) -> tuple[np.ndarray, ...]:
        """tau_i (without dry friction) and its gradient in (q, t) at the box centres; with
        ``gravity``, also G_i there."""
        n, model, data = self.n, self.model, self.data
        q = self.robot.configuration(zc[:, :n] @ self.Tinv.T)
        f = np.empty(zc.shape[0])
        g = np.zeros((zc.shape[0], n + 1))
        grav = np.empty(zc.shape[0])
        for b in range(zc.shape[0]):
            i = joint[b]
            pin.computeRNEADerivatives(model, data, q[b], v[b], a[b])
            f[b] = data.tau[i]
            g[b, :n] = data.dtau_dq[i]
            if jerk is not None:
                row = np.concatenate((data.M[:i, i], data.M[i, i:]))
                g[b, n] = data.dtau_dv[i] @ a[b] + row @ jerk[b]
            if gravity:
                grav[b] = pin.computeGeneralizedGravity(model, data, q[b])[i]
        rows = np.arange(zc.shape[0])
        f += self.fv[joint] * v[rows, joint]
        g[:, n] += self.fv[joint] * a[rows, joint]
        g[:, :n] = g[:, :n] @ self.Tinv  # d/dphi_m = sum_k d/dq_k dq_k/dphi_m
        return (f, g, grav) if gravity else (f, g)

    def moving_part(self, joint: np.ndarray, f: np.ndarray, grav: np.ndarray, w: np.ndarray,
                    h: np.ndarray, sv: np.ndarray, sa: np.ndarray, lips: np.ndarray
                    ) -> np.ndarray:
        """>= |tau_i - G_i| over the box, to first order about its centre: |f - G_i(c)| (each
        within eps) + sum_l sup|d(tau_i - G_i) / dphi_l| w_l + sup|d tau_i / dt| h, the slopes
        from the coefficient sums, sum_j Dm_ijl sup|q̈dj| + sum_jk DG_ijkl sup|q̇dj| sup|q̇dk|
        (any q), and ``lips``; + F_ci. Non-negative terms, rounded up."""
        n, c = self.n, self.curv
        slope = np.empty((joint.size, n))
        for i in np.unique(joint):
            sel = np.flatnonzero(joint == i)
            vv = (sv[sel, :, None] * sv[sel, None, :]).reshape(-1, n * n)
            slope[sel] = sa[sel] @ c.Dm[i] + vv @ c.DG[i].reshape(n * n, n)
        eps = self.eps[joint]
        return (np.abs(f - grav) + 2.0 * eps + np.einsum("bl,bl->b", slope, w) + lips * h
                + self.fc[joint]) * UP

    def to_q(self, z: np.ndarray) -> np.ndarray:
        """Points (phi, t) as (q, t)."""
        out = np.array(z, dtype=float, copy=True)
        out[..., :self.n] = z[..., :self.n] @ self.Tinv.T
        return out

    def to_phi(self, z: np.ndarray) -> np.ndarray:
        """Points (q, t) as (phi, t), whole-turn coordinates wrapped into [-pi, pi]."""
        out = np.array(z, dtype=float, copy=True)
        phi = z[..., :self.n] @ self.T.T
        turn = self.periodic[:self.n]
        phi[..., turn] = np.mod(phi[..., turn] + np.pi, 2.0 * np.pi) - np.pi
        out[..., :self.n] = phi
        return out

    def sups(self, tc: np.ndarray, h: np.ndarray, v: np.ndarray, a: np.ndarray,
             jerk: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """sup |q̇d|, |q̈d|, |jerk|, |snap| (or None) over the time boxes (B, n) each: the
        trajectory's bounds over the interval, or the value at the centre plus h times the
        next derivative's bound where that is smaller."""
        hh = h[:, None]
        if self.second_order_t:
            local = self.trajectory.derivative_bounds(np.maximum(tc - h, 0.0), tc + h)
            ss = local[:, 2]
            sj = np.minimum(local[:, 1], np.abs(jerk) + hh * ss)
            sa = np.minimum(local[:, 0], np.abs(a) + hh * sj)
        else:
            _, qdd_abs, jerk = self.global_sups
            sa = np.broadcast_to(qdd_abs, v.shape)
            sj, ss = np.broadcast_to(jerk, v.shape), None
        return np.abs(v) + hh * sa, sa, sj, ss

    def disc_bound(self, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray, v: np.ndarray,
                   a: np.ndarray, sv: np.ndarray, sa: np.ndarray, sj: np.ndarray,
                   only: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """The Fourier disc (:meth:`~boundtrack.analysis.spectrum.Spectrum.disc`) at the boxes'
        centre times plus how far the accelerations move over the time interval (sum_j
        sup|M_ij| h sup|jerk_j|), the Coriolis term (sum_jk sup|Gamma_ijk| sup|q̇dj| sup|q̇dk|),
        the friction's change and the dry friction; also each variable's share and the
        second-derivative bounds (B, n, n). Returns (bound of |tau_i|, bound of |tau_i - G_i|,
        shares, second-derivative bounds). With ``only`` (per joint, bool), the boxes of the
        other joints get inf (nothing known)."""
        n, c = self.n, self.curv
        out, inertia = np.full(zc.shape[0], np.inf), np.full(zc.shape[0], np.inf)
        share = np.zeros_like(zc)
        hess = np.full((zc.shape[0], n, n), np.inf)
        h = zw[:, n]
        rows = np.arange(zc.shape[0])
        for i in np.unique(joint):
            if only is not None and not only[i]:
                continue
            sel = np.flatnonzero(joint == i)
            out[sel], inertia[sel], share[sel, :n], hess[sel] = c.disc(
                int(i), zc[sel, :n], zw[sel, :n], a[sel], sa[sel], self.fv[i] * v[sel, i])
        share[:, n] = h * (np.einsum("bj,bj->b", c.Mabs[joint], sj)
                           + self.fv[joint] * sa[rows, joint])
        # the accelerations' change over the time interval, and the Coriolis terms
        for i in np.unique(joint):
            sel = np.flatnonzero(joint == i)
            hess[sel] += c.moving_hessian(int(i), h[sel, None] * sj[sel], sv[sel])
        rest = (share[:, n] + self.coriolis_bound(joint, sv) + self.fc[joint] + self.eps[joint])
        return out + rest, inertia + rest, share, hess

    def gravity_split(self, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray,
                      sv: np.ndarray, sa: np.ndarray, rest: np.ndarray | None) -> np.ndarray:
        """|tau_i| <= sup|G_i| over the box (:class:`~boundtrack.analysis.levers.Levers`, on the
        box of q that holds the box of phi) + a bound of the rest: the coefficient bound without
        G, or ``rest`` (the Fourier disc of tau_i - G_i) where smaller."""
        n = self.n
        theta = zc[:, :n] @ self.Tinv.T
        delta = zw[:, :n] @ self.absTinv.T
        grav = np.empty(zc.shape[0])
        for i in np.unique(joint):
            sel = np.flatnonzero(joint == i)
            grav[sel] = self.levers.bound(int(i), theta[sel], delta[sel])
        others = self.coefficient_bound(joint, sv, sa) - self.curv.Gsup[joint]
        return grav + (others if rest is None else np.minimum(others, rest))

    def coefficient_bound(self, joint: np.ndarray, sv: np.ndarray, sa: np.ndarray
                          ) -> np.ndarray:
        """|tau_i| <= sup|G_i| + sum_j sup|M_ij| |q̈dj| + sum_jk sup|Gamma_ijk| |q̇dj| |q̇dk| +
        f_vi |q̇di| + F_ci, each sup the sum of the coefficients' moduli (any q) and the
        trajectory's over the box's time interval."""
        c = self.curv
        rows = np.arange(joint.size)
        return (c.Gsup[joint] + np.einsum("bj,bj->b", c.Mabs[joint], sa)
                + self.coriolis_bound(joint, sv)
                + self.fv[joint] * sv[rows, joint] + self.fc[joint] + self.eps[joint])

    def coriolis_bound(self, joint: np.ndarray, sv: np.ndarray) -> np.ndarray:
        """sum_jk sup|Gamma_ijk| sv_j sv_k per box (B,)."""
        n = self.n
        out = np.empty(joint.size)
        for i in np.unique(joint):
            sel = np.flatnonzero(joint == i)
            vv = (sv[sel, :, None] * sv[sel, None, :]).reshape(-1, n * n)
            out[sel] = vv @ self.curv.Gabs[i].reshape(n * n)
        return out

    def bounds(self, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray,
               target: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lower, upper, split variable, rising) per box: |tau_i| at the centre less its
        allowance, the smallest of the upper bounds (module doc), the variable that contributes
        most to the one used, and per variable the direction (+1, -1; 0 if unknown) in which
        |tau_i| strictly increases over the whole box. With ``target`` (per box), bound 5 (the
        costliest) is computed only where it may come below it (the level that settles a
        box)."""
        n = self.n
        tc, h, w = zc[:, n], zw[:, n], zw[:, :n]
        _, v, a = self.trajectory.evaluate_many(tc)
        jerk = self.trajectory.jerk_many(tc) if self.second_order_t else None
        sv, sa, sj, ss = self.sups(tc, h, v, a, jerk)
        f, g, grav = self.points(zc, joint, v, a, jerk, gravity=True)
        Hqq, Hqt, Htt, lips = self.curv.second(joint, sv, sa, sj, ss, self.fv)
        rest = self.moving_part(joint, f, grav, w, h, sv, sa, lips)
        disc = None
        if self.curv.modes is not None and self.disc_joints[joint].any():
            disc, disc_rest, disc_share, hess = self.disc_bound(zc, zw, joint, v, a, sv, sa,
                                                                sj, only=self.disc_joints)
            Hqq = np.minimum(Hqq, hess)
            rest = np.minimum(rest, disc_rest)
        eps = self.eps[joint]
        lo, hi, share, radius = self.taylor(f, g, Hqq, Hqt, Htt, lips, w, h, eps)
        second = share.copy()
        time_part = self.time_part(g, Hqt, Htt, lips, w, h, eps)
        lo, hi, centre = self.dry(lo, hi, f, v, sa, h, joint)
        upper = np.minimum(np.maximum(np.abs(lo), np.abs(hi)) * UP,
                           self.coefficient_bound(joint, sv, sa) * UP)
        split_gravity = self.gravity_split(zc, zw, joint, sv, sa, rest) * UP
        use = split_gravity < upper
        upper = np.where(use, split_gravity, upper)
        if disc is not None:
            use &= self.disc_joints[joint]
            share[use] = disc_share[use]  # the lever's radius grows with the same widths
            use = disc * UP < upper
            upper = np.where(use, disc * UP, upper)
            share[use] = disc_share[use]
        # the cubic bound, where it may be the smallest (its remainder alone is below the rest)
        T3 = self.curv.third(joint, sa)
        R3 = np.einsum("blkm,bl,bk,bm->b", T3, w, w, w) / 6.0 * UP
        level = upper if target is None else np.minimum(upper, target)
        try_ = np.flatnonzero(np.abs(f) + R3 + time_part < level)
        if try_.size:
            k = try_
            H, E = self.hessians(zc[k], zw[k], joint[k], v[k], a[k], g[k], T3[k], Hqq[k])
            clo, chi, cshare, cradius = self.cubic(f[k], g[k], H, E, T3[k], R3[k], Hqt[k],
                                                   time_part[k], w[k], h[k], eps[k])
            clo, chi, _ = self.dry(clo, chi, f[k], v[k], sa[k], h[k], joint[k])
            cup = np.maximum(np.abs(clo), np.abs(chi)) * UP
            radius[k, :n] = np.minimum(radius[k, :n], cradius)
            lo[k], hi[k] = np.maximum(lo[k], clo), np.minimum(hi[k], chi)
            use = cup < upper[k]
            upper[k[use]] = cup[use]
            share[k[use]] = cshare[use]
        if self.coulomb:
            radius[:, n] = np.inf  # the dry term's slope in time is not bounded here
        lower = np.abs(centre) - eps
        sign = np.where(lo > 0, 1.0, np.where(hi < 0, -1.0, 0.0))
        rising = np.where((np.abs(g) > radius) & (zw > 0), np.sign(g) * sign[:, None], 0.0)
        # split along what widens the bound used, and a little along what widens bound 1 (a
        # share that misses part of its bound, such as the disc's Coriolis terms, would
        # otherwise keep halving variables that do not matter)
        return lower, upper, np.argmax(share + 0.25 * second, axis=1), rising

    def taylor(self, f: np.ndarray, g: np.ndarray, Hqq: np.ndarray, Hqt: np.ndarray,
               Htt: np.ndarray | None, lips: np.ndarray, w: np.ndarray, h: np.ndarray,
               eps: np.ndarray) -> tuple[np.ndarray, ...]:
        """Bound 1, second order about the centre with Hqq >= |d^2 tau / dphi^2| over the box:
        (lower and upper bound of tau_i, each variable's share, and per variable a bound of how
        far its derivative moves from the centre's over the box)."""
        n = self.n
        gq, gt = np.abs(g[:, :n]) + eps[:, None], np.abs(g[:, n]) + eps
        Hw = np.einsum("blk,bk->bl", Hqq, w)
        share = np.empty((f.size, n + 1))
        share[:, :n] = gq * w + 0.5 * w * Hw
        radius = np.empty((f.size, n + 1))
        radius[:, :n] = Hw + Hqt * h[:, None] + eps[:, None]
        if Htt is not None:
            cross = np.einsum("bl,bl->b", Hqt, w) * h
            share[:, :n] += 0.5 * Hqt * w * h[:, None]
            share[:, n] = gt * h + 0.5 * Htt * h**2 + 0.5 * cross
            radius[:, n] = np.einsum("bl,bl->b", Hqt, w) + Htt * h + eps
        else:
            share[:, n] = lips * h
            radius[:, n] = np.inf
        slack = share.sum(axis=1) * UP
        return f - eps - slack, f + eps + slack, share, radius

    def time_part(self, g: np.ndarray, Hqt: np.ndarray, Htt: np.ndarray | None,
                  lips: np.ndarray, w: np.ndarray, h: np.ndarray, eps: np.ndarray
                  ) -> np.ndarray:
        """>= |tau_i(q, t) - tau_i(q, tc)| for q in the box and t within h of its centre time
        tc: |s F_s(q, tc) + s^2 / 2 F_ss| <= h (|F_s(c, tc)| + sum_l sup|d^2 tau / dt dphi_l|
        w_l) + h^2 / 2 sup|F_ss| (F_s = d tau / dt), or h sup|d tau / dt| (``lips``) without
        second-order time bounds; rounded up (non-negative terms)."""
        if Htt is None:
            return lips * h * UP
        gt = np.abs(g[:, self.n]) + eps
        return (h * (gt + np.einsum("bl,bl->b", Hqt, w)) + 0.5 * Htt * h * h) * UP

    def dry(self, lo: np.ndarray, hi: np.ndarray, f: np.ndarray, v: np.ndarray,
            sa: np.ndarray, h: np.ndarray, joint: np.ndarray) -> tuple[np.ndarray, ...]:
        """With dry friction compensated, the enclosure [lo, hi] of tau_i without it widened
        by the range of F_ci tanh(q̇di / v_s) over the time interval (|q̇di - q̇di(tc)| <=
        h sup|q̈di|, tanh increasing), and the value at the centre: (lo, hi, centre)."""
        if not self.coulomb:
            return lo, hi, f
        rows = np.arange(f.size)
        vs, fc = self.robot.coulomb_velocity, self.fc[joint]
        spread = h * sa[rows, joint]
        vi = v[rows, joint]
        return (lo + fc * np.tanh((vi - spread) / vs), hi + fc * np.tanh((vi + spread) / vs),
                f + fc * np.tanh(vi / vs))

    def hessians(self, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray, v: np.ndarray,
                 a: np.ndarray, g: np.ndarray, T3: np.ndarray, Hqq: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """d^2 tau_i / dphi_l dphi_m at the box centres (time tc) by forward differences of
        Pinocchio's gradients, along each coordinate of non-zero width, and a bound of their
        error: (H (B, n, n), E (B, n, n)), symmetrized.

        The step q' = q + s Tinv[:, m] (s = FD_STEP, into the region) is taken in the joint
        coordinates Pinocchio gets. Taylor: g_l(q') - g_l(q) = s H_lm + s^2 / 2 d^3 tau /
        dphi_l dphi_m^2 (somewhere on the step), so the quotient is off by at most s / 2
        T3[l, m, m]; each gradient is within eps of its exact value (the allowance), 2 eps / s;
        q' is rounded to the nearest double, which moves it by at most 2^-52 max|q| ~ 1e-15
        (< 1e-10 s) along each coordinate: its share is 1e-10 sum_k Hqq[l, k] (Hqq >= |H| on
        the box); the quotient's own rounding is a few ulps of |H|, counted as 1e-12 |H|."""
        n, model, data = self.n, self.model, self.data
        B = zc.shape[0]
        H, E = np.zeros((B, n, n)), np.zeros((B, n, n))
        bb, mm = np.nonzero(zw[:, :n] > 0)
        if bb.size == 0:
            return H, E
        mid = 0.5 * (self.lo[:n] + self.hi[:n])
        sign = np.where(zc[bb, mm] > mid[mm], -1.0, 1.0)
        qc = zc[:, :n] @ self.Tinv.T
        qm = qc[bb] + (sign * FD_STEP)[:, None] * self.Tinv.T[mm]
        q = self.robot.configuration(qm)
        rows = np.empty((bb.size, n))
        ji = joint[bb]
        for r in range(bb.size):
            b = bb[r]
            pin.computeRNEADerivatives(model, data, q[r], v[b], a[b])
            rows[r] = data.dtau_dq[ji[r]]
        diff = (rows @ self.Tinv - g[bb, :n]) / (sign * FD_STEP)[:, None]
        H[bb, :, mm] = diff
        eps = self.eps[joint]
        tmm = T3[bb, :, mm, mm]  # (R, n): T3[l, m, m] for each step's m
        E[bb, :, mm] = (0.5 * FD_STEP * tmm + 2.0 * eps[bb, None] / FD_STEP
                        + 1e-10 * Hqq[bb].sum(axis=2) + 1e-12 * np.abs(diff)) * UP
        active = zw[:, :n] > 0
        both = active[:, :, None] & active[:, None, :]
        H = np.where(both, 0.5 * (H + np.swapaxes(H, 1, 2)), 0.0)
        E = np.where(both, 0.5 * (E + np.swapaxes(E, 1, 2)) * UP, 0.0)
        return H, E

    def cubic(self, f: np.ndarray, g: np.ndarray, H: np.ndarray, E: np.ndarray,
              T3: np.ndarray, R3: np.ndarray, Hqt: np.ndarray, time_part: np.ndarray,
              w: np.ndarray, h: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, ...]:
        """Bound 5, third order about the centre with the Hessian there (:meth:`hessians`):
        (lower and upper bound of tau_i, each variable's share, and per coordinate a bound of
        how far its derivative moves from the centre's over the box).

        For q = c + d in the box (|d_l| <= w_l) at the centre time, Taylor to second order
        with the Lagrange remainder: tau_i = f + g.d + d.H d / 2 + R, |R| <= R3 = sum_lkm T3_lkm
        w_l w_k w_m / 6. With H's error E and the allowance eps of f and g,
        g.d + d.H d / 2 <= sum_l max_{|d_l| <= w_l} (g_l d_l + H_ll d_l^2 / 2)
        + sum_{l != k} |H_lk| w_l w_k / 2 + sum_lk E_lk w_l w_k / 2 + eps sum_l w_l, each
        one-variable maximum exact (the ends, or the vertex -g_l / H_ll when H_ll < 0 puts it
        inside); the lower bound likewise with -g, -H. The time is added by ``time_part``
        (:meth:`time_part`). Unlike bound 1 this keeps the sign of H: near a maximum its only
        slack is the remainder, third order in the widths. Rounding: the sums mix signs, so
        instead of a factor each end is moved out by 1e-13 times the sum of the moduli of its
        terms (> 40 roundings of 2^-53 each)."""
        n = self.n
        gq = g[:, :n]
        diag = np.einsum("bll->bl", H)
        off = np.abs(H)
        idx = np.arange(n)
        off[:, idx, idx] = 0.0
        quad = 0.5 * np.einsum("blk,bl,bk->b", off + E, w, w)
        common = (quad + R3 + time_part + eps * (1.0 + w.sum(axis=1))) * UP
        up1, dn1 = _one_max(gq, diag, w), _one_max(-gq, -diag, w)
        mag = (np.abs(f) + np.abs(gq * w).sum(axis=1)
               + 0.5 * np.einsum("blk,bl,bk->b", np.abs(H), w, w) + common)
        hi = f + up1.sum(axis=1) + common + 1e-13 * mag
        lo = f - dn1.sum(axis=1) - common - 1e-13 * mag
        Hw = np.einsum("blk,bk->bl", np.abs(H) + E, w)
        Tw = 0.5 * np.einsum("blkm,bk,bm->bl", T3, w, w)
        radius = (Hw + Tw + Hqt * h[:, None] + eps[:, None]) * UP
        share = np.zeros((f.size, n + 1))
        share[:, :n] = w * (np.abs(gq) + 0.5 * np.abs(diag) * w
                            + np.einsum("blk,bk->bl", off + E, w) + Tw)
        share[:, n] = time_part
        return lo, hi, share, radius


def _one_max(g: np.ndarray, c: np.ndarray, w: np.ndarray) -> np.ndarray:
    """max over |d| <= w of g d + c d^2 / 2, elementwise: at the end d = sign(g) w, or at the
    vertex d = -g / c (value g^2 / (2 |c|)) when c < 0 puts it inside."""
    end = np.abs(g) * w + 0.5 * c * w * w
    inside = (c < 0) & (np.abs(g) < -c * w)
    vertex = g * g / (2.0 * np.where(inside, -c, 1.0))
    return np.where(inside, vertex, end)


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


def _split(zc: np.ndarray, zw: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two halves of each box along variable k: half-widths w/2 plus the rounding of the
    new centres (2.3e-16 |centre| >= 2u |centre|), so the halves cover the box exactly and the
    upper half's top is never below the parent's."""
    rows = np.arange(zc.shape[0])
    half = zw[rows, k] * 0.5
    c2, w2 = np.repeat(zc, 2, axis=0), np.repeat(zw, 2, axis=0)
    sign = np.tile([-1.0, 1.0], zc.shape[0])
    kk = np.repeat(k, 2)
    r2 = np.arange(c2.shape[0])
    c2[r2, kk] = c2[r2, kk] + sign * np.repeat(half, 2)
    w2[r2, kk] = np.repeat(half, 2) + 2.3e-16 * np.abs(c2[r2, kk]) + 1e-300
    return c2, w2


def _evaluate(prob: _Problem, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray,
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
# gravity-dominated joints: a search over q alone
# --------------------------------------------------------------------------------------------


class _GravitySearch:
    """For joints whose torque is mostly gravity: max over q of sup|G_i| + a bound of the rest at
    every time, a branch and bound over boxes of phi alone (no time; cheap per box).

    For q in a box Q (centre c, half-widths w) and any t, |tau_i(q, t)| <= |G_i(q)| + |tau_i - G_i|,
    and |tau_i - G_i| <= |M_i(c) q̈d(t) + f_vi q̇di(t)| + sum_j |M_ij(q) - M_ij(c)| A_j + |sum_jk
    Gamma_ijk q̇dj q̇dk| + F_ci <= ``rest(Q)`` = max_k |M_i(c) q̈d(t_k) + f_vi q̇di(t_k)| + h / 2
    (sum_j |M_ij(c)| J_j + f_vi A_i) + sum_j (eps + sum_l Dm_ijl w_l) A_j + sum_jk Gabs_ijk V_j V_k
    + F_ci, with t_k a grid of step h on [0, T] (every t is within h / 2 of one, and the slope of
    M_i(c) q̈d + f_vi q̇di is at most the h / 2 term's bracket), A, V, J the trajectory's guaranteed
    bounds of |q̈d|, |q̇d|, |jerk| over [0, T] and M(c) from CRBA (its error, and the grid values'
    1e-12, within eps). sup_Q |G_i| is the smallest of three: bound 5 on G_i alone (its Hessian at c
    by finite differences of Pinocchio's gravity derivatives, the remainder from the Fourier sums
    ``T3g``), bound 1 on G_i (``Hg``), and the lever
    (:class:`~boundtrack.analysis.levers.Levers`). So every box's sup|G_i| + rest(Q) bounds
    |tau_i| over Q x [0, T], and the largest over the boxes left (or settled) bounds F_i. A box is
    settled when that is within rtol of the largest centre value |G_i(c)| + rest at zero width
    seen (the search converges to max_q of that surrogate, which exceeds F_i by about the rest's
    slack)."""

    def __init__(self, prob: _Problem) -> None:
        self.p = prob
        tb = prob.global_sups
        self.V, self.A, self.J = (np.asarray(x, float) for x in tb)
        self.model, self.data = prob.model, prob.model.createData()
        t = np.linspace(0.0, prob.duration, TIME_GRID)
        self.dt = float(t[1] - t[0])
        _, self.v_grid, self.a_grid = prob.trajectory.evaluate_many(t)
        n = prob.n
        self.top, self.settled = np.zeros(n), np.full(n, -np.inf)
        self.zc, self.zw = np.zeros((0, n)), np.zeros((0, n))
        self.joint, self.up = np.zeros(0, dtype=int), np.zeros(0)
        self.split, self.started = np.zeros(0, dtype=int), np.zeros(n, dtype=bool)

    def centres(self, zc: np.ndarray, joint: np.ndarray) -> tuple[np.ndarray, ...]:
        """G_i, its phi-gradient and the row M_i at the centres (Pinocchio)."""
        p, n = self.p, self.p.n
        q = p.robot.configuration(zc @ p.Tinv.T)
        G, dG, M = np.empty(joint.size), np.empty((joint.size, n)), np.empty((joint.size, n))
        for b in range(joint.size):
            i = joint[b]
            dG[b] = pin.computeGeneralizedGravityDerivatives(self.model, self.data, q[b])[i]
            G[b] = self.data.g[i]
            m = pin.crba(self.model, self.data, q[b])
            M[b] = np.concatenate((m[:i, i], m[i, i:]))
        return G, dG @ p.Tinv, M, q

    def hessians(self, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray, q: np.ndarray,
                 dG: np.ndarray, T3: np.ndarray, Hg: np.ndarray) -> tuple[np.ndarray, ...]:
        """The Hessian of G_i at the centres and its error (as :meth:`_Problem.hessians`)."""
        p, n = self.p, self.p.n
        B = zc.shape[0]
        H, E = np.zeros((B, n, n)), np.zeros((B, n, n))
        bb, mm = np.nonzero(zw > 0)
        if bb.size:
            mid = 0.5 * (p.lo[:n] + p.hi[:n])
            sign = np.where(zc[bb, mm] > mid[mm], -1.0, 1.0)
            qm = p.robot.configuration((zc[bb] @ p.Tinv.T)
                                       + (sign * FD_STEP)[:, None] * p.Tinv.T[mm])
            rows = np.empty((bb.size, n))
            for r in range(bb.size):
                rows[r] = pin.computeGeneralizedGravityDerivatives(self.model, self.data,
                                                                   qm[r])[joint[bb[r]]]
            diff = (rows @ p.Tinv - dG[bb]) / (sign * FD_STEP)[:, None]
            H[bb, :, mm] = diff
            eps = p.eps[joint]
            E[bb, :, mm] = (0.5 * FD_STEP * T3[bb, :, mm, mm] + 2.0 * eps[bb, None] / FD_STEP
                            + 1e-10 * Hg[bb].sum(axis=2) + 1e-12 * np.abs(diff)) * UP
        both = (zw > 0)[:, :, None] & (zw > 0)[:, None, :]
        H = np.where(both, 0.5 * (H + np.swapaxes(H, 1, 2)), 0.0)
        E = np.where(both, 0.5 * (E + np.swapaxes(E, 1, 2)) * UP, 0.0)
        return H, E

    def bounds(self, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray,
               target: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(surrogate value at the centre, upper bound, split variable) per box; bound 5 only
        where it may come below ``target`` (per box) when given."""
        p, n, c = self.p, self.p.n, self.p.curv
        G, dG, M, q = self.centres(zc, joint)
        eps = p.eps[joint]
        Hg, T3 = c.Hg[joint], c.T3g[joint]
        # rest(Q): the inertial, Coriolis and friction terms at every time
        slope = np.einsum("bjl,bl->bj", c.Dm[joint], zw)
        vv = np.outer(self.V, self.V).reshape(n * n)
        still = c.Gabs[joint].reshape(-1, n * n) @ vv + p.fc[joint]
        # max over the time grid of |M_i(c) q̈d + f_vi q̇di|, plus half a step times its slope
        grid = np.abs(M @ self.a_grid.T + p.fv[joint, None] * self.v_grid[:, joint].T)
        between = 0.5 * self.dt * (np.abs(M) @ self.J + p.fv[joint] * self.A[joint])
        rest0 = ((grid.max(axis=1) * (1 + 1e-12) + between + eps * (1.0 + self.A.sum()))
                 * UP + still)
        rest = (rest0 + slope @ self.A) * UP
        # sup |G_i| over the box: bound 1, the lever, bound 5
        taylor = (np.abs(G) + eps + ((np.abs(dG) + eps[:, None]) * zw).sum(axis=1)
                  + 0.5 * np.einsum("blk,bl,bk->b", Hg, zw, zw)) * UP
        theta, delta = zc @ p.Tinv.T, zw @ p.absTinv.T
        lever = np.empty(joint.size)
        for i in np.unique(joint):
            sel = np.flatnonzero(joint == i)
            lever[sel] = p.levers.bound(int(i), theta[sel], delta[sel])
        grav = np.minimum(taylor, lever)
        share = zw * (np.abs(dG) + 0.5 * np.einsum("blk,bk->bl", Hg, zw))
        R3 = np.einsum("blkm,bl,bk,bm->b", T3, zw, zw, zw) / 6.0 * UP
        level = grav if target is None else np.minimum(grav, target - rest)
        k = np.flatnonzero(np.abs(G) + R3 < level)
        if k.size:
            H, E = self.hessians(zc[k], zw[k], joint[k], q[k], dG[k], T3[k], Hg[k])
            zero = np.zeros(k.size)
            lo, hi, cshare, _ = p.cubic(G[k], np.column_stack((dG[k], zero)), H, E, T3[k],
                                        R3[k], np.zeros((k.size, n)), zero, zw[k], zero,
                                        eps[k])
            cub = np.maximum(np.abs(lo), np.abs(hi)) * UP
            use = cub < grav[k]
            grav[k[use]] = cub[use]
            share[k[use]] = cshare[use, :n]
        share = share + 0.25 * zw * (np.abs(dG) + 0.5 * np.einsum("blk,bk->bl", Hg, zw))
        share += zw * (c.Dm[joint].transpose(0, 2, 1) @ self.A)  # the rest's slopes
        share[zw <= 0] = -1.0
        return np.abs(G) + rest0, (grav + rest) * UP, np.argmax(share, axis=1)

    def begin(self, joint: int, best: np.ndarray) -> None:
        """Add joint ``joint``'s whole region as one box (``best``: its attained values)."""
        p, n = self.p, self.p.n
        mid = 0.5 * (p.lo[:n] + p.hi[:n])
        wid = np.maximum(p.hi[:n] - mid, mid - p.lo[:n]) * (1 + 1e-15) + 1e-300
        zc, zw = mid[None].copy(), np.where(p.rel[joint], wid, 0.0)[None]
        j = np.array([joint])
        low, up, split = self.bounds(zc, zw, j)
        self.started[joint] = True
        self.top[joint] = max(self.top[joint], best[joint], low[0])
        self._push(zc, zw, j, up, split)

    def _push(self, zc: np.ndarray, zw: np.ndarray, joint: np.ndarray, up: np.ndarray,
              split: np.ndarray) -> None:
        self.zc, self.zw = np.vstack((self.zc, zc)), np.vstack((self.zw, zw))
        self.joint = np.concatenate((self.joint, joint))
        self.up, self.split = np.concatenate((self.up, up)), np.concatenate((self.split, split))

    def step(self, best: np.ndarray, rtol: float, batch: int) -> None:
        """Settle the boxes within rtol of their joint's best value, then split the largest
        (up to ``batch`` per joint)."""
        np.maximum(self.top, best, out=self.top)
        done = self.up <= self.top[self.joint] * (1.0 + rtol)
        np.maximum.at(self.settled, self.joint[done], self.up[done])
        keep = ~done
        if self.joint.size and not keep.all():
            self.zc, self.zw, self.joint = self.zc[keep], self.zw[keep], self.joint[keep]
            self.up, self.split = self.up[keep], self.split[keep]
        if not self.joint.size:
            return
        joints = np.unique(self.joint)
        quota = max(1, max(batch, self.joint.size // 16) // joints.size)
        order = np.concatenate([sel[np.argsort(-self.up[sel])[:quota]] for sel in
                                (np.flatnonzero(self.joint == i) for i in joints)])
        keep = np.ones(self.joint.size, dtype=bool)
        keep[order] = False
        cc, cw = _split(self.zc[order], self.zw[order], self.split[order])
        cj, cu = np.repeat(self.joint[order], 2), np.repeat(self.up[order], 2)
        self.zc, self.zw, self.joint = self.zc[keep], self.zw[keep], self.joint[keep]
        self.up, self.split = self.up[keep], self.split[keep]
        low, cup, csplit = self.bounds(cc, cw, cj)
        np.maximum.at(self.top, cj, low)
        self._push(cc, cw, cj, np.minimum(cup, cu), csplit)

    def result(self) -> np.ndarray:
        """Per joint, the bound found (inf for joints not searched)."""
        n = self.p.n
        out = np.full(n, np.inf)
        open_max = np.full(n, -np.inf)
        if self.joint.size:
            np.maximum.at(open_max, self.joint, self.up)
        out[self.started] = np.maximum(self.settled, open_max)[self.started]
        return out


# --------------------------------------------------------------------------------------------
# attained values, and the search
# --------------------------------------------------------------------------------------------


def rest_bound(prob: _Problem, points: int = REST_GRID) -> np.ndarray:
    """Per joint, >= |tau_i - G_i| over the region and [0, T] [N.m or N]: the coefficient bound
    without gravity (:meth:`_Problem.coefficient_bound`) at each time of a grid of step h,
    sum_j sup|M_ij| |q̈dj(t)| + sum_jk sup|Gamma_ijk| |q̇dj(t)| |q̇dk(t)| + f_vi |q̇di(t)|, its
    largest value plus h / 2 times its slope bound (sum_j sup|M_ij| J_j + sum_jk sup|Gamma_ijk|
    (A_j V_k + V_j A_k) + f_vi A_i, with V, A, J the trajectory's guaranteed bounds of |q̇d|,
    |q̈d|, |jerk| over [0, T]: between two grid points a function of slope <= L is at most the
    larger end plus L h / 2); + F_ci and the allowance. Where the trajectory gives no
    guaranteed jerk bound, the coefficient bound with V and A alone. The accelerations of the
    joints do not all peak at once, which the grid sees and V, A do not."""
    c, n = prob.curv, prob.n
    V, A, J = prob.global_sups
    Gabs = c.Gabs.reshape(n, n * n)
    whole = c.Mabs @ A + Gabs @ np.outer(V, V).reshape(n * n) + prob.fv * V
    if prob.time_guaranteed:
        t = np.linspace(0.0, prob.duration, points)
        _, v, a = prob.trajectory.evaluate_many(t)
        v, a = np.abs(v), np.abs(a)
        vv = (v[:, :, None] * v[:, None, :]).reshape(points, n * n)
        grid = (a @ c.Mabs.T + vv @ Gabs.T + v * prob.fv) * (1 + 1e-12)
        slope = (c.Mabs @ J + Gabs @ (np.outer(A, V) + np.outer(V, A)).reshape(n * n)
                 + prob.fv * A)
        whole = np.minimum(whole, grid.max(axis=0) + 0.5 * (t[1] - t[0]) * slope)
    return (whole + prob.fc + prob.eps) * UP


def _lever_rest(prob: _Problem, rtol: float, time_limit: float) -> np.ndarray:
    """Per joint, >= F_i: sup|G_i| over the region from its lever (:func:`~boundtrack.analysis.
    levers.lever_sup`, over the coordinates below i alone, to LEVER_RTOL rtol) plus
    :func:`rest_bound` (module doc, bound 6), for the joints whose torque is mostly gravity
    (inf for the others); ``time_limit`` [s] shared by them."""
    n = prob.n
    rest = rest_bound(prob)
    grav = np.full(n, np.inf)
    heavy = np.flatnonzero(prob.curv.Gsup > GRAVITY_SHARE * prob.scale)
    # fewest coordinates below first: the time a joint leaves goes to the next ones
    heavy = sorted(heavy, key=lambda i: prob.levers.below(int(i)).size)
    end = _time.perf_counter() + time_limit
    for k, i in enumerate(heavy):
        share = max(0.0, end - _time.perf_counter()) / (len(heavy) - k)
        grav[i], _ = lever_sup(prob.levers, int(i), prob.lo[:n], prob.hi[:n],
                               rtol=LEVER_RTOL * rtol, time_limit=share)
    return (grav + rest) * UP


def feedforward_at(robot: Robot, trajectory: Trajectory, z: np.ndarray, coulomb: bool = False
                   ) -> np.ndarray:
    """The feedforward torques (B, n) by Pinocchio's RNEA at the points z (B, n + 1) =
    (joint coordinates [rad or m], time [s])."""
    z = np.atleast_2d(np.asarray(z, dtype=float))
    n = robot.nv
    _, v, a = trajectory.evaluate_many(z[:, n])
    q = robot.configuration(z[:, :n])
    pool = pin.ModelPool(robot.model, 1)
    tau = pin.rneaInParallel(1, pool, np.ascontiguousarray(q.T), np.ascontiguousarray(v.T),
                             np.ascontiguousarray(a.T)).T
    return tau + feedforward_friction(robot, v, coulomb)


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
            grad[n] += fc / vs * a[i] / np.cosh(v[i] / vs) ** 2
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


def _start(prob: _Problem, coulomb: bool, samples: int, seed: int, starts: int = 8
           ) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the best value found from ``samples`` random points of the region (and of
    time) by local searches from the ``starts`` best of them for that joint: (values,
    points)."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(prob.lo, prob.hi, size=(samples, prob.lo.size))
    tau = np.abs(feedforward_at(prob.robot, prob.trajectory, z, coulomb))
    order = np.argsort(tau, axis=0)[::-1]
    values, where = np.zeros(prob.n), np.zeros((prob.n, prob.lo.size))
    for k in range(min(starts, samples)):
        v, w = _best_points(prob.robot, prob.trajectory, prob.lo, prob.hi, coulomb,
                            z[order[k]])
        better = v > values
        values[better], where[better] = v[better], w[better]
    return values, where


def _polish_best(prob: _Problem, coulomb: bool, s: _Search, polished: np.ndarray) -> None:
    """A local search from each joint's best box centre that has risen since the last one
    (``polished``, updated): a higher best value settles more boxes."""
    for i in np.flatnonzero(s.best > polished):
        value, z = _polish(prob.robot, prob.trajectory, prob.lo, prob.hi, coulomb, int(i),
                           prob.to_q(s.best_z[i]))
        if value > s.best[i]:
            s.best[i], s.best_z[i] = value, prob.to_phi(z)
        polished[i] = s.best[i]


def _initial_boxes(prob: _Problem, pieces: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    done; ``max_boxes`` and ``time_limit`` [s]: the budget (the bound stays guaranteed when it
    runs out, only less tight). ``progress``, when given, is called every half second with the
    seconds spent and the largest ratio of a joint's bound so far to its best value."""
    if trajectory.dof != robot.nv:
        raise InputError(f"the trajectory has {trajectory.dof} joints, {robot.name} has "
                         f"{robot.nv}: give one value per joint")
    if not (np.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (0.0 < rtol < 1.0):
        raise InputError(f"rtol must be a fraction in (0, 1), got {rtol!r}")
    start = _time.perf_counter()
    prob = _Problem(robot, trajectory, duration, within_limits, coulomb)
    n = prob.n
    best, best_q = _start(prob, coulomb, samples, seed)
    best_z = prob.to_phi(best_q)
    zc, zw, joint = _initial_boxes(prob, max(1, int(np.ceil(duration / 0.5))))
    zc, zw, joint, up, split, seen_z, seen_j, seen_low = _evaluate(
        prob, zc, zw, joint, np.full(joint.size, np.inf))
    s = _Search(zc=zc, zw=zw, joint=joint, upper=up, split=split, best=best.copy(),
                best_z=best_z.copy(), settled=np.full(n, -np.inf))
    s.take(seen_low, seen_z, seen_j)
    s.settle(rtol)
    polished = s.best.copy()
    next_polish = _time.perf_counter() + POLISH_EVERY
    next_report = _time.perf_counter()
    # gravity's lever plus the rest: joints it settles leave the branch and bound at once
    outer = _lever_rest(prob, rtol, LEVER_SHARE * time_limit)
    done = outer <= s.best * (1.0 + rtol)
    s._keep(~done[s.joint])
    heavy = prob.curv.Gsup > GRAVITY_SHARE * prob.scale  # joints whose torque is mostly gravity
    gs = _GravitySearch(prob)
    while (s.upper.size and s.evaluated < max_boxes
           and _time.perf_counter() - start < time_limit):
        if _time.perf_counter() - start > GRAVITY_AFTER * time_limit:
            # joints still far from settled get the search over q alone, one step a pass
            far = heavy & (s.open_max(n) > (1.0 + GRAVITY_GAP) * s.best)
            for i in np.flatnonzero(far & ~gs.started):
                gs.begin(int(i), s.best)
            if gs.joint.size:
                gs.step(s.best, rtol, batch)
        # up to 1/16 of the open boxes a batch (each pass copies them all once), at most
        # 16 batches (~1 s of work past the time limit)
        pc, pw, pj, pu, pk = s.pop(min(max(batch, s.upper.size // 16), 16 * batch))
        cc, cw = _split(pc, pw, pk)
        cc, cw, cj, up, split, seen_z, seen_j, seen_low = _evaluate(
            prob, cc, cw, np.repeat(pj, 2), np.repeat(pu, 2), s.best * (1.0 + rtol))
        s.take(seen_low, seen_z, seen_j)
        s.push(cc, cw, cj, up, split)
        if _time.perf_counter() > next_polish:
            _polish_best(prob, coulomb, s, polished)
            next_polish = _time.perf_counter() + POLISH_EVERY
        s.settle(rtol)
        if progress is not None and _time.perf_counter() > next_report:
            now = np.maximum(np.maximum(s.settled, s.open_max(n)), s.best)
            now = np.minimum(np.where(done, np.inf, now), np.minimum(gs.result(), outer))
            progress(_time.perf_counter() - start, float(np.max(now / np.maximum(s.best, 1e-300))))
            next_report = _time.perf_counter() + 0.5
    open_max = s.open_max(n)
    bound = np.maximum(np.maximum(s.settled, open_max), s.best) * UP
    bound = np.minimum(np.where(done, np.inf, bound), np.maximum(gs.result(), s.best) * UP)
    bound = np.minimum(bound, np.maximum(outer, s.best) * UP)
    attained, where = _best_points(robot, trajectory, prob.lo, prob.hi, coulomb,
                                   prob.to_q(s.best_z))
    return TightBound(
        bound=bound, attained=attained, where_q=where[:, :n],
        where_t=where[:, n], converged=~np.isfinite(open_max) | (bound <= attained * (1 + rtol)),
        boxes=int(s.evaluated),
        seconds=_time.perf_counter() - start, rtol=rtol,
        region=LIMITS if within_limits else ALL, scale=prob.scale,
        time_guaranteed=prob.time_guaranteed,
    )
