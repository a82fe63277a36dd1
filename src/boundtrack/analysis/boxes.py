"""One box of (q, t): guaranteed bounds of a joint's feedforward torque over it.

The branch and bound of :mod:`~boundtrack.analysis.tight` bounds, for each joint i,

    F_i = max over t in [0, T] and q in the region of |tau_i(q, t)|,
    tau_i = M_i(q) q̈d(t) + C_i(q, q̇d(t)) q̇d(t) + G_i(q) + f_vi q̇di(t) [+ F_ci tanh(q̇di / v_s)],

by cutting the region x [0, T] into boxes. This module holds what it knows of one box.

A box is a centre c and half-widths w in z = (phi, t) (phi the joint coordinates, as cumulative
angles along chains of parallel axes: :mod:`~boundtrack.analysis.spectrum`; t the time). Its
upper bound (:meth:`Problem.bounds`) is the smallest of five, all guaranteed:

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
   coefficient sums of its slopes times the widths (:meth:`Problem.moving_part`), whichever is
   smaller. First order, tight for wide boxes of the joint-limit box.
4. *The Fourier disc*: the modes of G_i + M_i q̈d(tc) turned by the box's centre, each within the
   disc that holds the arc its phase sweeps (:meth:`~boundtrack.analysis.spectrum.Spectrum.disc`).
   Its cost per box grows with the number of modes, so it is evaluated only for joints with at
   most :data:`DISC_MODES` of them (a 7-joint arm without parallel axes has thousands).
5. *Third order with the Hessian*: Taylor's theorem to second order about the centre with the
   exact gradient and the Hessian there (finite differences of Pinocchio's gradients, their
   error bounded: :meth:`Problem.hessians`), the remainder from the Fourier sums of third
   derivatives (``T3``), and the time as in 1 (:meth:`Problem.cubic`). It keeps the Hessian's
   sign, so near a maximum its only slack is third order in the widths, where bound 1 has
   |H| w^2 / 2.


The lower bound of a box is |tau_i(c)|, a value the arm attains. :func:`moving_bounds` bounds
|tau_i - G_i| and |tau_i| over the whole region and run (each mode's terms combined at each time
of a refined grid, their moduli summed).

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
coefficient bound of |tau_i| over the whole run,
:attr:`~boundtrack.analysis.tight.TightBound.scale`), several orders above those errors. NumPy
is used instead of an arbitrary-precision ball library: python-flint 0.6 (arb balls) installs
here from its wheel and costs about 0.07 us per ball operation from Python,
but an RNEA with derivatives in 7 joints takes thousands of them plus the interpreter's work
(~1 ms a box), against ~5 us for Pinocchio's ``computeRNEADerivatives`` and vector operations on
whole batches of boxes; the search visits hundreds of thousands of boxes on a 6-joint arm.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..control.trajectories import Trajectory
from ..errors import InputError
from ..model.robot import Robot
from .chain import Chain, chain, parallel
from .levers import Levers
from .spectrum import TURN, UP, Spectrum, parallel_map

#: Relative allowance for Pinocchio's and the FFT's floating-point errors (module doc).
ALLOWANCE = 1e-10
#: Step of the finite differences of Pinocchio's gradients that give the Hessian at a box's
#: centre [rad or m] (2^-17: exact in binary; see :meth:`Problem.hessians` for its error).
FD_STEP = 2.0**-17
#: The Fourier disc is evaluated for the joints with at most this many modes (its cost per box
#: grows with them: thousands on a 7-joint arm without parallel axes, where it is left out).
DISC_MODES = 256
#: Points of the first time grid on which :func:`moving_bounds` takes the maximum of the
#: coefficient sums (refined where needed), and the most times it evaluates in one refinement.
REST_GRID = 257
REST_EDGES = 16384

ALL = "all configurations"
LIMITS = "the joint-limit box (q inside the position limits)"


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


class Problem:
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


def halves(zc: np.ndarray, zw: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def moving_bounds(prob: Problem, points: int = REST_GRID, rounds: int = 8
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, bounds over the region and [0, T] of |tau_i - G_i| and of |tau_i| [N.m or N].

    At each time the Fourier modes of sum_j M_ij q̈dj(t) + sum_jk Gamma_ijk q̇dj(t) q̇dk(t)
    (and with G_i) are combined and their moduli summed
    (:meth:`~boundtrack.analysis.spectrum.Spectrum.moving_sums`, valid for every configuration),
    + f_vi |q̇di(t)|: the terms' cancellations within a mode count, and the joints'
    accelerations do not all peak at once. Over [0, T] the maximum of that is found on a grid
    that is refined where it could still be exceeded: between two grid points h apart a
    function of slope <= L is at most the larger end plus L h / 2, with L from the
    trajectory's guaranteed bounds V, A, J of |q̇d|, |q̈d|, |jerk| (the modes' moduli times
    (J, A_j V_k + V_j A_k), + f_vi A_i); intervals whose bound is within 1e-3 of the best
    value are kept as they are, the others split in 4, ``rounds`` times at most (the bound of
    every interval left counts). Where the trajectory gives no guaranteed jerk bound, the sums
    of each term's moduli with V and A alone (``Mabs``, ``Gabs``). + F_ci and the allowance."""
    c, n = prob.curv, prob.n
    V, A, J = prob.global_sups
    Gabs = c.Gabs.reshape(n, n * n)
    rest = c.Mabs @ A + Gabs @ np.outer(V, V).reshape(n * n) + prob.fv * V
    whole = c.Gsup + rest
    if prob.time_guaranteed:
        speed = np.concatenate((J, (np.outer(A, V) + np.outer(V, A)).reshape(n * n)))
        for i in range(n):
            got = _sums_over_time(prob, i, speed, points, rounds)
            rest[i], whole[i] = min(rest[i], got[0]), min(whole[i], got[1])
    return ((rest + prob.fc + prob.eps) * UP, (whole + prob.fc + prob.eps) * UP)


def _sums_over_time(prob: Problem, i: int, speed: np.ndarray, points: int, rounds: int
                    ) -> tuple[float, float]:
    """max over [0, T] of joint i's two sums (:func:`moving_bounds`), each a guaranteed bound:
    the grid's values, refined where an interval's bound (larger end + slope h / 2) could
    exceed them."""
    n, fv = prob.n, float(prob.fv[i])
    edges = np.linspace(0.0, prob.duration, points)
    found = np.zeros(2)
    held = np.zeros(2)  # the bounds of intervals no longer refined
    for depth in range(rounds + 1):
        _, v, a = prob.trajectory.evaluate_many(edges)
        vv = (v[:, :, None] * v[:, None, :]).reshape(edges.size, n * n)
        rest, whole, total = prob.curv.moving_sums(i, a, vv)
        friction = fv * np.abs(v[:, i]) * UP
        values = np.stack((rest + friction, whole + friction))  # (2, P)
        slope = (total[1:] @ speed + fv * prob.global_sups[1][i]) * UP
        pairs = edges.reshape(-1, 2) if depth else np.stack((edges[:-1], edges[1:]), axis=1)
        ends = (values.reshape(2, -1, 2) if depth
                else np.stack((values[:, :-1], values[:, 1:]), axis=2))
        upper = (ends.max(axis=2) + 0.5 * slope * (pairs[:, 1] - pairs[:, 0])) * UP
        found = np.maximum(found, values.max(axis=1))
        open_ = np.any(upper > found[:, None] * (1 + 1e-3), axis=0)
        if depth == rounds or not open_.any() or 8 * np.count_nonzero(open_) > REST_EDGES:
            return tuple(np.maximum(np.maximum(held, found), upper.max(axis=1)))
        held = np.maximum(held, upper[:, ~open_].max(axis=1, initial=0.0))
        sub = np.linspace(0.0, 1.0, 5)
        lo, hi = pairs[open_, 0:1], pairs[open_, 1:2]
        cut = lo + (hi - lo) * sub  # 4 intervals per open one, as pairs of their ends
        edges = np.stack((cut[:, :-1], cut[:, 1:]), axis=2).reshape(-1)
    raise AssertionError("unreachable")


def rest_bound(prob: Problem, points: int = REST_GRID) -> np.ndarray:
    """Per joint, >= |tau_i - G_i| over the region and [0, T] [N.m or N]
    (:func:`moving_bounds`)."""
    return moving_bounds(prob, points)[0]
