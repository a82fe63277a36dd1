"""A bound of one joint's torque with a few joint angles kept exact: partial sums of its modes.

Joint i's torque is a sum of Fourier modes (:meth:`~boundtrack.analysis.spectrum.Spectrum.
combined_modes`),

    tau_i(phi, t) = sum_a c_a(t) exp(i a.phi) [+ F_ci],
    c_a(t) = g_a + sum_j m_aj q̈dj(t) + sum_jk gamma_ajk q̇dj(t) q̇dk(t)  (+ f_vi q̇di(t) in a = 0).

Split the coordinates into S, three revolute ones (:data:`KEPT`), and R, the others. For fixed
phi_S and t,

    |tau_i| <= F(phi_S, t) = sum over the modes b of R of |P_b(phi_S, t)|,
    P_b = sum over the modes a with a_R = b of c_a(t) exp(i a_S.phi_S),

whatever phi_R is. F keeps the cancellations between modes that differ in S only, over the
range of S the region allows (the joint limits), where the sum of every mode's modulus
(:func:`~boundtrack.analysis.boxes.moving_bounds`) takes every phase as free. On the Panda's
first joint, whose torque has no gravity and whose box of limits binds joints 2, 4 and 6, that
sum is 2.4 times the largest torque; F over joints 2, 3 and 4 is 1.01 times it. Without
gravity (``gravity=False``) the same bounds |tau_i - G_i|: g_a left out of c_a(t), for a joint
whose gravity is bounded by its lever (:mod:`~boundtrack.analysis.levers`).

sup F over the region and [0, T] is bounded by a branch and bound over boxes of (phi_S, t):
over a box (centre phi_c, half-widths w; times tc +- h), with d_a = c_a(tc) exp(i a_S.phi_c),

    F <= sum_b |sum_{a in b} d_a cos(x_a)| + sum_a |d_a| sin(x_a) + h sum_a D_a + (modes left out)

where x_a = min(|a_S|.w, pi / 2) (exp(i a_S.delta) lies on an arc of that half-angle, so in
the disc of centre cos x_a and radius sin x_a) and D_a = sum over the columns of |coefficient|
times the box's bound of |d/dt| of q̈d and q̇dj q̇dk (the trajectory's guaranteed bounds of
|q̇d|, |q̈d| and |jerk| over the time interval); the modes that
:meth:`~boundtrack.analysis.spectrum.Spectrum.moving_sums` leaves out add their moduli times the
largest |q̈d| and |q̇dj q̇dk|. The box with the largest bound is split in half along the
variable whose share of the slack is largest, until the largest bound is within ``rtol`` of
the largest F found at a box centre or of the target, or the time is up; the result is the
largest bound of a box (guaranteed whenever it stops). Rounding as in
:mod:`~boundtrack.analysis.boxes`: sums of non-negative terms, raised by 1e-9 of the moduli
summed.
"""

from __future__ import annotations

import itertools
import time as _time
from collections.abc import Callable

import numpy as np

from .boxes import Problem
from .spectrum import UP

#: How many revolute coordinates the partial sums keep exact.
KEPT = 3
#: Share of the weight of joint i's modes (at the largest |q̈d| and |q̇dj q̇dk|) bounded by
#: their moduli rather than kept in the partial sums (fewer modes, each box evaluated faster).
SHARE = 1e-2
#: Boxes split per batch.
BATCH = 128
#: Boxes whose widest mode turns by more than this [rad] also get the disc's bound (the
#: second-order one is the tighter for narrower boxes).
DISC_FROM = 0.3
#: Points of (phi_S, t) at which each choice of the kept coordinates is tried.
TRIES = 64


def joint_modes(prob: Problem, i: int, gravity: bool = True) -> tuple[np.ndarray, ...]:
    """Joint i's modes as :meth:`~boundtrack.analysis.spectrum.Spectrum.combined_modes` gives
    them; without ``gravity``, those of tau_i - G_i (the coefficients' column of G_i, its
    left-out and total moduli, set to 0: the inertial and Coriolis columns do not depend on
    gravity)."""
    modes, revolute, coef, tail, total = prob.curv.combined_modes(i)
    if not gravity:
        coef, tail, total = coef.copy(), tail.copy(), total.copy()
        coef[:, 0] = 0.0
        tail[0] = total[0] = 0.0
    return modes, revolute, coef, tail, total


class _Modes:
    """Joint i's modes grouped by their part in R, for the kept coordinates ``kept`` (those of
    tau_i - G_i without ``gravity``)."""

    def __init__(self, prob: Problem, i: int, kept: tuple[int, ...], share: float = SHARE,
                 gravity: bool = True) -> None:
        n = prob.n
        modes, _, coef, tail, total = joint_modes(prob, i, gravity)
        # the lightest modes, up to SHARE of the weight, bounded by their moduli instead
        V, A, _ = prob.global_sups
        scale = np.concatenate(([1.0], A, np.outer(V, V).reshape(n * n)))
        size = np.abs(coef)
        weight = size @ scale
        order = np.argsort(weight)
        light = order[: int(np.searchsorted(np.cumsum(weight[order]), share * weight.sum()))]
        heavy = np.ones(weight.size, dtype=bool)
        heavy[light] = False
        if heavy.sum() == 0:
            heavy[order[-1]] = True
        tail = tail + size[~heavy].sum(axis=0) * (1 + 1e-9)
        modes, coef = modes[heavy], coef[heavy]
        rest = np.ones(n, dtype=bool)
        rest[list(kept)] = False
        # sort the modes by their part in R, so that each group is a slice
        keys = np.unique(modes[:, rest], axis=0, return_inverse=True)[1].ravel()
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        self.starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        self.kept = list(kept)
        self.a_s = modes[order][:, self.kept].astype(float)  # (K, s)
        # the distinct parts in S (at most 5^s), so that each box takes that many exponentials
        self.s_modes, self.s_of = np.unique(self.a_s, axis=0, return_inverse=True)
        self.s_of = self.s_of.ravel()
        # and of |a_S| (at most 3^s): the arcs' half-angles, their sines and cosines
        self.reach, self.reach_of = np.unique(np.abs(self.a_s), axis=0, return_inverse=True)
        self.reach_of = self.reach_of.ravel()
        self.coef = coef[order]  # (K, 1 + n + n^2)
        self.zero = int(np.flatnonzero(~modes[order].any(axis=1))[0]) if np.any(
            ~modes.any(axis=1)) else -1
        self.tail, self.total = tail, total
        self.fv = float(prob.fv[i])
        self.i = i


def _x(prob: Problem, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q̈d, q̇dj q̇dk) at the times t (P, n + n^2), q̇d and q̈d there."""
    n = prob.n
    _, v, a = prob.trajectory.evaluate_many(t)
    vv = (v[:, :, None] * v[:, None, :]).reshape(t.size, n * n)
    return np.concatenate((a, vv), axis=1), v, a


def _bounds(prob: Problem, m: _Modes, zc: np.ndarray, zw: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_box_bounds`, :data:`BATCH` boxes at a time (each holds a row per mode)."""
    parts = [_box_bounds(prob, m, zc[k:k + BATCH], zw[k:k + BATCH])
             for k in range(0, zc.shape[0], BATCH)]
    return tuple(np.concatenate(p) for p in zip(*parts))  # type: ignore[return-value]


def _box_bounds(prob: Problem, m: _Modes, zc: np.ndarray, zw: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per box (centres zc, half-widths zw (B, s + 1): the kept coordinates, then t): the
    upper bound of F over it (the smaller of the disc's and the second-order one, module doc),
    F at its centre, and each variable's share of the slack."""
    n, i = prob.n, m.i
    B = zc.shape[0]
    tc, h = zc[:, -1], zw[:, -1]
    x, v, a = _x(prob, tc)
    jerk = prob.trajectory.jerk_many(tc)
    sv, sa, sj, ss = prob.sups(tc, h, v, a, jerk)
    # the modes' coefficients at tc (K per distinct time: boxes split in q share theirs)
    _, first, which = np.unique(tc, return_index=True, return_inverse=True)
    which = which.ravel()
    c = (x[first] @ m.coef[:, 1:].T + m.coef[:, 0])[which]  # (B, K)
    if m.zero >= 0:
        c[:, m.zero] += m.fv * v[:, i]
    phase = np.exp(1j * (zc[:, :-1] @ m.s_modes.T))[:, m.s_of]
    d = c * phase
    reach = m.reach  # (R, s) the distinct |a_S|
    arcs = zw[:, :-1] @ reach.T  # (B, R) the largest |a_S . delta| over the box
    theta = arcs[:, m.reach_of]  # (B, K)
    size = np.abs(d)
    groups = np.add.reduceat(d, m.starts, axis=1)  # P_b at the centre
    V, A, _ = prob.global_sups
    left = m.tail[0] + m.tail[1:] @ np.concatenate((A, np.outer(V, V).reshape(n * n)))
    value = np.abs(groups).sum(axis=1) + left  # F at the centre, the modes left out at most
    guard = 1e-9 * (np.abs(x) @ m.total[1:] + m.total[0] + m.fv * np.abs(v[:, i]))
    extra = left + guard + prob.fc[i] + prob.eps[i]
    # |d/dt| of q̈d and q̇dj q̇dk over the time interval: (jerk, q̈dj q̇dk + q̇dj q̈dk)
    rate = np.concatenate((sj, (sa[:, :, None] * sv[:, None, :]
                                + sv[:, :, None] * sa[:, None, :]).reshape(B, n * n)), axis=1)
    drift = h * (rate @ m.total[1:] + m.fv * sa[:, i])
    share = np.empty_like(zc)
    if ss is None or jerk is None:
        return _disc(m, d, size, arcs, zw, drift, extra, share), value, share
    # second order: c_a(tc + tau) exp(i a.(phi_c + delta)) = the affine part
    # d_a (1 + i a.delta) + cdot_a e^(i a.phi_c) tau, within |c_a| theta^2 / 2 +
    # |cdot_a| h theta + h^2 C2_a / 2 (C2_a: |coefficients| times the bound of |d^2/dt^2| of
    # q̈d and q̇dj q̇dk); the sum over b of |affine part| is convex, so its maximum over the box
    # is at a vertex
    xdot = np.concatenate((jerk, (a[:, :, None] * v[:, None, :]
                                  + v[:, :, None] * a[:, None, :]).reshape(B, n * n)), axis=1)
    cdot = (xdot[first] @ m.coef[:, 1:].T)[which]
    if m.zero >= 0:
        cdot[:, m.zero] += m.fv * a[:, i]
    curve = np.concatenate((ss, (2.0 * sa[:, :, None] * sa[:, None, :]
                                 + sv[:, :, None] * sj[:, None, :]
                                 + sj[:, :, None] * sv[:, None, :]).reshape(B, n * n)), axis=1)
    c2 = curve @ m.total[1:] + m.fv * sj[:, i]
    grad = np.stack([np.add.reduceat(d * m.a_s[:, l], m.starts, axis=1)
                     for l in range(m.a_s.shape[1])], axis=2)  # (B, Nb, s)
    slope = np.add.reduceat(cdot * phase, m.starts, axis=1)  # (B, Nb)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=zc.shape[1])))
    step = corners[None] * zw[:, None, :]  # (B, 2^(s + 1), s + 1)
    affine = (groups[:, None, :] + 1j * np.einsum("bnl,bcl->bcn", grad, step[:, :, :-1])
              + slope[:, None, :] * step[:, :, -1:])
    top = np.abs(affine).sum(axis=2).max(axis=1)
    moved = np.abs(cdot) * theta
    remainder = (0.5 * np.einsum("bk,bk->b", size, theta**2) + h * moved.sum(axis=1)
                 + 0.5 * h * h * c2)
    upper = (top + remainder + extra) * UP
    share[:, :-1] = (np.abs(grad).sum(axis=1) + _by_reach(m, size * theta) @ reach) * zw[:, :-1]
    share[:, -1] = np.abs(slope).sum(axis=1) * h + 0.5 * h * h * c2 + h * moved.sum(axis=1)
    # wide boxes: the disc, where it is smaller
    wide = np.flatnonzero(arcs.max(axis=1) > DISC_FROM)
    if wide.size:
        dshare = share[wide].copy()
        disc = _disc(m, d[wide], size[wide], arcs[wide], zw[wide], drift[wide], extra[wide],
                     dshare)
        better = disc < upper[wide]
        upper[wide[better]] = disc[better]
        share[wide[better]] = dshare[better]
    return upper, value, share


def _by_reach(m: _Modes, values: np.ndarray) -> np.ndarray:
    """``values`` (B, K) summed over the modes of each distinct |a_S| (B, R)."""
    out = np.zeros((values.shape[0], m.reach.shape[0]))
    for r in range(m.reach.shape[0]):
        out[:, r] = values[:, m.reach_of == r].sum(axis=1)
    return out


def _disc(m: _Modes, d: np.ndarray, size: np.ndarray, arcs: np.ndarray, zw: np.ndarray,
          drift: np.ndarray, extra: np.ndarray, share: np.ndarray) -> np.ndarray:
    """The disc's bound of F over the boxes (exp(i a.delta) in the disc of centre cos(theta'),
    radius sin(theta'), theta' = min(theta, pi / 2); ``arcs`` the half-angles theta per
    distinct |a_S|) plus the coefficients' ``drift`` over the time interval and ``extra``;
    fills ``share``."""
    clipped = np.minimum(arcs, 0.5 * np.pi)
    sin, cos = np.sin(clipped), np.cos(clipped)
    spread = _by_reach(m, size) * sin  # (B, R)
    weight = np.where(arcs > 0, spread / np.maximum(arcs, 1e-300), 0.0)
    share[:, :-1] = (weight @ m.reach) * zw[:, :-1]
    share[:, -1] = drift
    return (np.abs(np.add.reduceat(d * cos[:, m.reach_of], m.starts, axis=1)).sum(axis=1)
            + spread.sum(axis=1) + drift + extra) * UP


def _choose(prob: Problem, i: int, lo: np.ndarray, hi: np.ndarray, t_peak: float, seed: int,
            end: float = np.inf, gravity: bool = True) -> tuple[tuple[int, ...] | None, float]:
    """The kept coordinates for joint i: of every choice of :data:`KEPT` revolute coordinates
    its torque depends on, the one whose F is smallest at :data:`TRIES` random points at the
    time ``t_peak`` [s] (None: fewer than two such coordinates); the choices tried by the time
    ``end`` (perf_counter) when that comes first. Also that smallest F (sup F is above it)."""
    n = prob.n
    modes, revolute, coef, _, _ = joint_modes(prob, i, gravity)
    if not gravity:  # the coordinates tau_i - G_i depends on
        modes = modes[np.any(coef != 0, axis=1)]
    free = [k for k in range(n) if revolute[k] and np.any(modes[:, k]) and hi[k] > lo[k]]
    if len(free) < 2:
        return None, np.inf
    rng = np.random.default_rng(seed)
    best, choice = np.inf, None
    for kept in itertools.combinations(free, min(KEPT, len(free))):
        if choice is not None and _time.perf_counter() > end:
            break
        m = _Modes(prob, i, kept, gravity=gravity)
        pts = rng.uniform(lo[list(kept)], hi[list(kept)], size=(TRIES, len(kept)))
        zc = np.concatenate((pts, np.full((TRIES, 1), t_peak)), axis=1)
        _, value, _ = _bounds(prob, m, zc, np.zeros_like(zc))
        if value.max() < best:
            best, choice = float(value.max()), kept
    return choice, best


def partial_bound(prob: Problem, i: int, target: float, *, rtol: float, time_limit: float,
                  t_peak: float, seed: int = 0, share: float = SHARE, ceiling: float = np.inf,
                  gravity: bool = True, tick: Callable[[float], None] | None = None
                  ) -> tuple[float, float]:
    """(a guaranteed bound of |tau_i| over the region and [0, T], the largest F found at a box
    centre, the modes left out counted at their largest) by the branch and bound of the module
    doc, stopped when the bound is within ``rtol`` of max(``target``, that F) or after
    ``time_limit`` [s] (inf, 0 when the joint's
    torque depends on fewer than two revolute coordinates or the trajectory has no guaranteed
    jerk bound, or F at the points :func:`_choose` tries already reaches ``ceiling``, a bound
    held: sup F is above it, so the search could not do better). Without ``gravity``, of
    |tau_i - G_i| instead (:func:`joint_modes`). ``share``: the weight of the
    modes bounded by their moduli (:data:`SHARE`);
    ``tick``, when given, is called after each batch with the bound so far."""
    if not prob.time_guaranteed:
        return np.inf, 0.0
    end = _time.perf_counter() + time_limit
    n = prob.n
    lo, hi = prob.lo[:n], prob.hi[:n]
    kept, floor = _choose(prob, i, lo, hi, t_peak, seed,
                          end=_time.perf_counter() + 0.1 * time_limit, gravity=gravity)
    if kept is None or floor >= ceiling:
        return np.inf, 0.0
    m = _Modes(prob, i, kept, share, gravity)
    s = len(kept)
    blo = np.append(lo[list(kept)], 0.0)
    bhi = np.append(hi[list(kept)], prob.duration)
    pieces = [2] * s + [128]
    grids = [np.linspace(blo[k], bhi[k], p + 1) for k, p in enumerate(pieces)]
    cells = np.array(list(itertools.product(*[range(p) for p in pieces])))
    left = np.stack([grids[k][cells[:, k]] for k in range(s + 1)], axis=1)
    right = np.stack([grids[k][cells[:, k] + 1] for k in range(s + 1)], axis=1)
    zc, zw = 0.5 * (left + right), 0.5 * (right - left) * (1 + 1e-12)
    up, found, share = _bounds(prob, m, zc, zw)
    best = float(found.max())
    done = 0.0  # the largest bound of a box settled
    while up.size and _time.perf_counter() < end:
        goal = max(target, best) * (1.0 + rtol)
        settled = up <= goal
        if settled.any():
            done = max(done, float(up[settled].max()))
            zc, zw, up, share = zc[~settled], zw[~settled], up[~settled], share[~settled]
        if not up.size:
            break
        take = np.argsort(up)[::-1][:BATCH]
        rest = np.ones(up.size, dtype=bool)
        rest[take] = False
        k = np.argmax(share[take], axis=1)
        pc, pw = zc[take], zw[take]
        rows = np.arange(take.size)
        cc, cw = np.repeat(pc, 2, axis=0), np.repeat(pw, 2, axis=0)
        sign = np.tile([-1.0, 1.0], take.size)
        kk, rr = np.repeat(k, 2), np.repeat(rows, 2)
        halfw = pw[rr, kk] * 0.5
        cc[np.arange(cc.shape[0]), kk] += sign * halfw
        cw[np.arange(cc.shape[0]), kk] = halfw * (1 + 1e-12) + 2.3e-16 * np.abs(
            cc[np.arange(cc.shape[0]), kk]) + 1e-300
        cup, cfound, cshare = _bounds(prob, m, cc, cw)
        best = max(best, float(cfound.max()))
        zc, zw = np.concatenate((zc[rest], cc)), np.concatenate((zw[rest], cw))
        up, share = np.concatenate((up[rest], cup)), np.concatenate((share[rest], cshare))
        if tick is not None:
            tick(max(done, float(up.max(initial=0.0))))
    return max(done, float(up.max(initial=0.0))), best
