"""For joints whose torque is mostly gravity: a branch and bound over boxes of q alone.

The search of :mod:`~boundtrack.analysis.tight` cuts (q, t); where gravity dominates a joint's
torque, time matters little and a search over q alone, with a bound of the rest of the torque at
every time, gets close faster (one dimension fewer, no time). :class:`GravitySearch` runs in
turns with the main search for the joints still far from settled after a share of the time
limit, and each joint's result is the smaller of the two bounds.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .boxes import FD_STEP, Problem, halves
from .spectrum import UP

#: Points of the time grid on which the search takes the inertial term's maximum.
TIME_GRID = 1001


class GravitySearch:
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

    def __init__(self, prob: Problem) -> None:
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
        """The Hessian of G_i at the centres and its error (as
        :meth:`~boundtrack.analysis.boxes.Problem.hessians`)."""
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

    def turn(self, far: np.ndarray, best: np.ndarray, rtol: float, batch: int) -> None:
        """Start the joints ``far`` (per joint, bool) from settled that have not started, then
        take one :meth:`step`."""
        for i in np.flatnonzero(far & ~self.started):
            self.begin(int(i), best)
        if self.joint.size:
            self.step(best, rtol, batch)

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
        cc, cw = halves(self.zc[order], self.zw[order], self.split[order])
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
