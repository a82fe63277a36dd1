"""The trigonometric structure of an arm's dynamics, as bounds over boxes of joint angles.

Every entry of M(q) is a trigonometric polynomial of degree <= 2 in each revolute angle (the
kinetic energy is quadratic in the body velocities, each linear in the cos and sin of each joint
angle), G(q) one of degree <= 1, and the Christoffel symbols Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j
- dM_jk/dq_i) / 2 are again of degree <= 2. So M and G are known exactly from their values on a
grid of 5 angles per joint: their Fourier coefficients c_a (modes a in {-2..2} per joint), by an
FFT (a prismatic joint enters as a quadratic in its travel, from 3 samples of its stroke).
:class:`Spectrum` turns them into bounds valid over a whole region or over a box:

- sup |f| <= sum_a |c_a|, sup |d f / dq_l| <= sum_a |c_a| |a_l| and sup |d^2 f / dq_l dq_k| <=
  sum_a |c_a| |a_l a_k| (everywhere);
- over a box phi +- w, with d_a = c_a exp(i a.phi): each exp(i a.dphi) lies on an arc of
  half-angle x = sum_l |a_l| w_l, so in the disc of centre cos(x') and radius sin(x'),
  x' = min(x, pi / 2); f and its second derivatives are then enclosed by sums whose centres keep
  the modes' cancellations (:meth:`Spectrum.disc`).

Coordinates. Along a chain of revolute joints with parallel axes (each turning a whole turn in the
region) the search uses the cumulative angles phi = T q (:func:`parallel_map`), on which the
torques of the joints beyond depend alone; T is unimodular, so phi covers the same torus.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ..model.robot import Robot
from .chain import Chain, parallel

#: A revolute joint's whole turn: slightly more than [-pi, pi], so that every angle (mod 2 pi)
#: is inside it despite pi's rounding.
TURN = 3.1415926535898
#: Turns a sum of non-negative terms rounded to nearest into an upper bound (fewer than 60
#: roundings of at most 2^-53 each).
UP = 1.0 + 1e-13
#: Share of the weight of the modes of tau_i - G_i (at the trajectory's largest |q̈d| and |q̇d|)
#: that :meth:`Spectrum.moving_sums` bounds mode by mode (the modes' own moduli, summed)
#: instead of keeping their combinations: it costs at most that share of the rest's bound.
MOVING_SHARE = 1e-3


def parallel_map(ch: Chain, whole_turn: np.ndarray) -> np.ndarray:
    """The integer matrix T of the coordinates phi = T q the search uses: along a chain of
    revolute joints with parallel axes, each turning a whole turn in the region, the cumulative
    angles phi_c = phi_parent +- q_c (the orientation of the bodies they carry, on which the
    torques of the joints beyond depend alone); the other coordinates are kept. T is
    unimodular, so phi covers the same torus of configurations."""
    n = len(ch.idx)
    T = np.eye(n, dtype=int)
    model = ch.model
    for j in range(1, ch.njoints):
        p = int(model.parents[j])
        i = ch.idx[j]
        if p == 0 or not (ch.revolute[j] and ch.revolute[p]):
            continue
        if not (whole_turn[i] and whole_turn[ch.idx[p]]):
            continue
        axis = np.asarray(model.jointPlacements[j].rotation) @ ch.axes[j]
        if not parallel(axis, ch.axes[p]):
            continue
        sign = 1 if float(axis @ ch.axes[p]) > 0 else -1
        T[i] = T[ch.idx[p]]
        T[i, i] += sign
    return T


# --------------------------------------------------------------------------------------------
# curvature bounds from the Fourier coefficients of G and M
# --------------------------------------------------------------------------------------------


def _axis_rule(revolute: bool, lo: float, hi: float) -> tuple[np.ndarray, ...]:
    """(sample points, sup |d/dq|, sup |d^2/dq^2| and sup |d^3/dq^3| of each basis function) of
    one coordinate: 5 angles and the modes 0, 1, 2, -2, -1 (FFT order) for a revolute joint; 3
    points of the stroke and 1, s, s^2 (s = (q - mid) / half in [-1, 1]) for a prismatic one."""
    if revolute:
        k = np.array([0.0, 1.0, 2.0, -2.0, -1.0])
        return 2.0 * np.pi * np.arange(5) / 5.0 - np.pi, np.abs(k), k**2, np.abs(k) ** 3
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 1e-12)
    return (np.array([mid - half, mid, mid + half]), np.array([0.0, 1.0, 2.0]) / half,
            np.array([0.0, 0.0, 2.0]) / half**2, np.zeros(3))


def _combined_modes(coef: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, ...]:
    """The modes (rows of ``coef``, columns G_i, M_ij, Gamma_ijk) that :meth:`Spectrum.
    moving_sums` keeps whole: the heaviest at ``scale`` (the largest |q̈d| and |q̇dj q̇dk|)
    until what is left weighs less than :data:`MOVING_SHARE`, and every mode of G_i (few:
    degree 1 per angle); with the moduli of the others summed per column and of all of them
    (each (columns,)), and the rows kept."""
    size = np.abs(coef)
    weight = size @ scale
    order = np.argsort(weight)[::-1]
    cum = np.cumsum(weight[order])
    keep = np.zeros(coef.shape[0], dtype=bool)
    if cum.size and cum[-1] > 0:
        keep[order[: int(np.searchsorted(cum, (1.0 - MOVING_SHARE) * cum[-1])) + 1]] = True
    keep |= size[:, 0] > 1e-12 * (size[:, 0].sum() + weight.sum())
    return coef[keep], size[~keep].sum(axis=0) * (1 + 1e-9), size.sum(axis=0), np.flatnonzero(keep)


def _to_coefficients(values: np.ndarray, axis: int, revolute: bool) -> np.ndarray:
    """Samples along ``axis`` turned into basis coefficients (see :func:`_axis_rule`)."""
    if revolute:
        return np.fft.fft(values, axis=axis) / 5.0
    v = np.moveaxis(values, axis, 0)
    out = np.stack((v[1], 0.5 * (v[2] - v[0]), 0.5 * (v[2] + v[0]) - v[1]))
    return np.moveaxis(out, 0, axis)


def _derivative(coef: np.ndarray, axis: int, revolute: bool, half: float) -> np.ndarray:
    """Coefficients of the derivative along ``axis`` (i k c_k; or (c1, 2 c2, 0) / half)."""
    if revolute:
        shape = [1] * coef.ndim
        shape[axis] = 5
        return coef * (1j * np.array([0.0, 1.0, 2.0, -2.0, -1.0]).reshape(shape))
    c = np.moveaxis(coef, axis, 0)
    out = np.stack((c[1], 2.0 * c[2], np.zeros_like(c[0]))) / half
    return np.moveaxis(out, 0, axis)


class Spectrum:
    """Fourier-coefficient bounds of G, M and Gamma of one arm (module doc) in the search's
    coordinates phi = T q (:func:`parallel_map`), per joint i:

    ``Hg[i]``, ``Hm[i, j]``, ``HG[i, j, k]`` (n, n): bounds of |d^2 / dphi_l dphi_k| of G_i,
    M_ij, Gamma_ijk; ``Dm[i, j]``, ``DG[i, j, k]`` (n,): of |d / dphi_l| of M_ij, Gamma_ijk;
    ``Mabs[i, j]``, ``Gabs[i, j, k]``, ``Gsup[i]``: of |M_ij|, |Gamma_ijk|, |G_i|;
    ``T3g[i]``, ``T3m[i, j]`` (n, n, n): of |d^3 / dphi_l dphi_k dphi_m| of G_i, M_ij, and
    ``T3c[i]`` of that of sum_jk Gamma_ijk q̇dj q̇dk whenever |q̇dj| <= ``vmax[j]`` (each valid for
    every configuration of the region; SI units). ``relevant[i, l]``: whether tau_i depends on
    phi_l (beyond ``leak[i]``, a bound of the change of tau_i when all the others turn, given
    the trajectory's largest |q̇d| ``vmax`` and |q̈d| ``amax``)."""

    def __init__(self, robot: Robot, lo: np.ndarray, hi: np.ndarray, vary: np.ndarray,
                 T: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> None:
        n = robot.nv
        axes = [int(k) for k in np.flatnonzero(vary)]
        rev = robot.revolute
        rules = [_axis_rule(bool(rev[k]), lo[k], hi[k]) for k in axes]
        shape = tuple(len(r[0]) for r in rules)
        base = np.where(rev & (lo == -TURN), 0.0, 0.5 * (lo + hi))
        grid = list(itertools.product(*[r[0] for r in rules])) or [()]
        Tinv = np.rint(np.linalg.inv(T)).astype(int)
        model, data = robot.model, robot.model.createData()
        G = np.empty((len(grid), n))
        M = np.empty((len(grid), n, n))
        for s, point in enumerate(grid):
            phi = base.copy()
            phi[axes] = point
            q = robot.configuration(Tinv @ phi)
            G[s] = pin.computeGeneralizedGravity(model, data, q)
            upper = np.triu(pin.crba(model, data, q))
            M[s] = upper + np.triu(upper, 1).T
        CG, CM = G.reshape(shape + (n,)), M.reshape(shape + (n, n))
        for a, k in enumerate(axes):
            CG = _to_coefficients(CG, a, bool(rev[k]))
            CM = _to_coefficients(CM, a, bool(rev[k]))
        self.n, self.axes, self.shape, self.T = n, axes, shape, T
        self._rev = [bool(rev[k]) for k in axes]
        self._half = [max(0.5 * (hi[k] - lo[k]), 1e-12) for k in axes]
        d1, d2, d3, moving = self._weights(rules)
        self._fill(CG, CM, d1, d2, d3, vmax, amax)
        self._relevance(CG, CM, moving, vmax, amax)
        self.modes = self._modes(CG, CM, amax) if all(self._rev) else None

    def _weights(self, rules: list) -> tuple:
        """Per coefficient (flattened) and coordinate: sup |d/dphi| (N, n), the pair weights
        sup |d^2 / dphi_l dphi_k| (N, n, n) and the triple weights sup |d^3 / dphi_l dphi_k
        dphi_m| (N, n, n, n) of its basis function (a product of one function per coordinate:
        the sups of the derivatives of each factor, of the order its coordinate appears; a
        function of a slice of coefficients, so that they are made a slice at a time), and
        whether it varies along each coordinate (N, n)."""
        n = self.n
        N = int(np.prod(self.shape)) if self.shape else 1
        d1, d2 = np.zeros((N, n)), np.zeros((N, n, n))
        moving = np.zeros((N, n), dtype=bool)
        idx = (np.array(list(itertools.product(*[range(s) for s in self.shape])))
               if self.shape else np.zeros((1, 0), dtype=int))
        for a, k in enumerate(self.axes):
            d1[:, k] = rules[a][1][idx[:, a]]
            moving[:, k] = idx[:, a] != 0
        for a, k in enumerate(self.axes):
            d2[:, k, :] = d1[:, k, None] * d1
            d2[:, k, k] = rules[a][2][idx[:, a]]
        r2 = np.zeros((N, n))
        r3 = np.zeros((N, n))
        for a, k in enumerate(self.axes):
            r2[:, k], r3[:, k] = rules[a][2][idx[:, a]], rules[a][3][idx[:, a]]

        def d3(rows: slice) -> np.ndarray:
            """The triple weights (rows, n, n, n) of the coefficients ``rows``."""
            e1, e2, e3 = d1[rows], r2[rows], r3[rows]
            out = e1[:, :, None, None] * e1[:, None, :, None] * e1[:, None, None, :]
            for k in self.axes:
                for m in range(n):  # k twice, m once
                    if m != k:
                        out[:, k, k, m] = out[:, k, m, k] = out[:, m, k, k] = e2[:, k] * e1[:, m]
                out[:, k, k, k] = e3[:, k]
            return out

        return d1, d2, d3, moving

    def _dM(self, CM: np.ndarray) -> np.ndarray:
        """Coefficients of dM_jk / dq_l as [..., j, k, l], with d/dq_l = sum_m T[m, l]
        d/dphi_m."""
        n, nd = self.n, len(self.shape)
        dq = np.zeros(CM.shape[:nd] + (n, n, n), dtype=complex)
        for a, m in enumerate(self.axes):
            d = _derivative(CM, a, self._rev[a], self._half[a])
            for k in np.flatnonzero(self.T[m]):
                dq[..., k] += self.T[m, k] * d
        return dq

    def _christoffel(self, dq: np.ndarray, i: int) -> np.ndarray:
        """Coefficients of Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2 as [..., j, k]."""
        nd = len(self.shape)
        row = dq[..., i, :, :]  # dM_ij / dq_k as [..., j, k]
        return 0.5 * (row + np.swapaxes(row, nd, nd + 1) - dq[..., :, :, i])

    def _fill(self, CG: np.ndarray, CM: np.ndarray, d1: np.ndarray, d2: np.ndarray,
              d3: Callable[[slice], np.ndarray], vmax: np.ndarray, amax: np.ndarray) -> None:
        n = self.n
        N = d1.shape[0]
        pair = d2.reshape(N, n * n)
        aG = np.abs(CG).reshape(N, n)
        aM = np.abs(CM).reshape(N, n, n)
        self.Gsup = aG.sum(axis=0)
        self.Hg = (aG.T @ pair).reshape(n, n, n)
        self.Mabs = aM.sum(axis=0)
        self.Hm = (aM.reshape(N, n * n).T @ pair).reshape(n, n, n, n)
        self.Dm = (aM.reshape(N, n * n).T @ d1).reshape(n, n, n)
        self.Gabs = np.zeros((n, n, n))
        self.DG = np.zeros((n, n, n, n))
        self.HG = np.zeros((n, n, n, n, n))
        self._agam = np.zeros((n, N, n, n))
        dq = self._dM(CM)
        coriolis = np.zeros((N, n))  # per coefficient, sum_jk |Gamma_ijk's| vmax_j vmax_k
        vv = np.outer(vmax, vmax).reshape(n * n)
        self._moving = []
        for i in range(n):
            gam = self._christoffel(dq, i).reshape(N, n * n)
            self._moving.append(_combined_modes(
                np.concatenate((CG.reshape(N, n)[:, i:i + 1], CM.reshape(N, n, n)[:, i], gam),
                               axis=1), np.concatenate(([0.0], amax, vv))))
            ag = np.abs(gam)
            self._agam[i] = ag.reshape(N, n, n)
            self.Gabs[i] = ag.sum(axis=0).reshape(n, n)
            self.DG[i] = (ag.T @ d1).reshape(n, n, n)
            self.HG[i] = (ag.T @ pair).reshape(n, n, n, n)
            coriolis[:, i] = ag @ vv
        T3g, T3m, T3c = np.zeros((n, n**3)), np.zeros((n * n, n**3)), np.zeros((n, n**3))
        for start in range(0, N, 2048):
            rows = slice(start, min(N, start + 2048))
            triple = d3(rows).reshape(-1, n**3)
            T3g += aG[rows].T @ triple
            T3m += aM[rows].reshape(-1, n * n).T @ triple
            T3c += coriolis[rows].T @ triple
        self.T3g, self.T3c = T3g.reshape(n, n, n, n), T3c.reshape(n, n, n, n)
        self.T3m = T3m.reshape(n, n, n, n, n)
        slack = 1.0 + 1e-9  # the FFT's rounding (module doc)
        for name in ("Gsup", "Hg", "Mabs", "Hm", "Dm", "Gabs", "DG", "HG", "T3g", "T3m", "T3c"):
            setattr(self, name, getattr(self, name) * slack)

    def _relevance(self, CG: np.ndarray, CM: np.ndarray, moving: np.ndarray,
                   vmax: np.ndarray, amax: np.ndarray) -> None:
        """relevant[i, l] and leak[i] (class doc): a coordinate is left out of joint i's search
        when the coefficients that vary along it weigh less than 1e-13 of |tau_i|'s scale."""
        n = self.n
        N = moving.shape[0]
        aG = np.abs(CG).reshape(N, n)
        aM = np.abs(CM).reshape(N, n, n)
        weight = aG + aM @ amax + np.einsum("injk,j,k->ni", self._agam, vmax, vmax)  # (N, n)
        total = weight.sum(axis=0)
        per = moving.T.astype(float) @ weight  # [l, i]: weight of the coefficients moving along l
        self.relevant = (per.T > 1e-13 * total[:, None])
        self.leak = 2.0 * np.sum(np.where(self.relevant, 0.0, per.T), axis=1) * (1 + 1e-9)
        del self._agam

    def _modes(self, CG: np.ndarray, CM: np.ndarray, amax: np.ndarray) -> list[tuple]:
        """Per joint i, the Fourier modes of G_i and M_ij that matter: (modes alpha (N_i, n),
        coefficients (N_i, 1 + n) of G_i, M_i1..M_in, the summed moduli of the modes left out
        (1 + n,) and of their second derivatives (1 + n, n, n), and -a_l a_k for l <= k),
        keeping the largest modes until what is left out weighs < 1e-5 of the total (weight
        |g_a| + sum_j |m_a^j| max|q̈dj|): what is left out is added to the bounds."""
        n = self.n
        N = int(np.prod(self.shape)) if self.shape else 1
        freq = np.array([0, 1, 2, -2, -1])
        idx = (np.array(list(itertools.product(*[range(s) for s in self.shape])))
               if self.shape else np.zeros((1, 0), dtype=int))
        alpha = np.zeros((N, n), dtype=int)
        for a, k in enumerate(self.axes):
            alpha[:, k] = freq[idx[:, a]]
        out = []
        for i in range(n):
            coef = np.concatenate((CG[..., i].reshape(N, 1), CM[..., i, :].reshape(N, n)), axis=1)
            weight = np.abs(coef[:, 0]) + np.abs(coef[:, 1:]) @ amax
            order = np.argsort(weight)[::-1]
            cum = np.cumsum(weight[order])
            total = cum[-1] if cum.size else 0.0
            keep = order[: int(np.searchsorted(cum, (1.0 - 1e-5) * total)) + 1]
            left = np.ones(N, dtype=bool)
            left[keep] = False
            tail = np.abs(coef[left]).sum(axis=0) * (1 + 1e-9)
            pair = np.abs(alpha[left, :, None] * alpha[left, None, :]).astype(float)
            tail2 = np.einsum("mc,mlk->clk", np.abs(coef[left]), pair) * (1 + 1e-9)
            a = alpha[keep].astype(float)
            lo, hi = np.triu_indices(n)
            # the FFT's samples start at -pi: f(phi) = sum_a c_a exp(i a.(phi + pi)), so the
            # coefficients of exp(i a.phi) are c_a (-1)^(sum_l a_l)
            sign = np.where(alpha[keep].sum(axis=1) % 2 == 0, 1.0, -1.0)
            out.append((a, coef[keep] * sign[:, None], tail, tail2, -(a[:, lo] * a[:, hi])))
        return out

    def disc(self, i: int, phi: np.ndarray, w: np.ndarray, qdd: np.ndarray, sa: np.ndarray,
             friction: np.ndarray) -> tuple[np.ndarray, ...]:
        """Over the boxes phi +- w, for the accelerations ``qdd`` (B, n) (within ``sa`` (B, n)
        of the modes left out): sup |G_i + sum_j M_ij q̈dj + friction|, sup |sum_j M_ij q̈dj +
        friction|, each coordinate's share of the first's spread, and bounds of its second
        derivatives |d^2 / dphi_l dphi_k| (B, n, n).
        With d_a = c_a exp(i a.phi), each exp(i a.dphi) lies on an arc of half-angle
        x = |a|.w, so in the disc of centre cos(x') and radius sin(x'), x' = min(x, pi / 2);
        the sums keep the modes' cancellations in their centres."""
        alpha, coef, tail, tail2, pairs = self.modes[i]
        n = self.n
        turn = np.exp(1j * (phi @ alpha.T))
        dg = coef[:, 0] * turn  # G_i's modes
        dm = (qdd @ coef[:, 1:].T) * turn  # those of sum_j M_ij q̈dj
        d = dg + dm
        half = np.minimum(w @ np.abs(alpha).T, 0.5 * np.pi)
        cos, sin = np.cos(half), np.sin(half) * (1 + 1e-15)
        size = np.abs(d)
        dk, dr = d.real * cos, size * sin
        value = (np.abs(dk.sum(axis=1) + friction) + dr.sum(axis=1) + tail[0]
                 + sa @ tail[1:]) * UP
        inertia = (np.abs((dm.real * cos).sum(axis=1) + friction)
                   + (np.abs(dm) * sin).sum(axis=1) + sa @ tail[1:]) * UP
        share = (size @ np.abs(alpha)) * w  # each coordinate's part of the spread
        upper = np.abs(dk @ pairs) + dr @ np.abs(pairs)
        lo, hi = np.triu_indices(n)
        hess = np.empty((phi.shape[0], n, n))
        hess[:, lo, hi] = upper
        hess[:, hi, lo] = upper
        hess = (hess + tail2[0] + np.einsum("bj,jlk->blk", sa, tail2[1:])) * UP
        return value, inertia, share, hess

    def second(self, joint: np.ndarray, sv: np.ndarray, sa: np.ndarray, sj: np.ndarray,
               ss: np.ndarray | None, fv: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per box (its joint, and the sups over its time interval of |q̇d|, |q̈d|, |jerk|,
        |snap| (B, n), or ss None): bounds of |d^2 tau / dq dq| (B, n, n), |d^2 tau / dt dq|
        (B, n), |d^2 tau / dt^2| (B,) and |d tau / dt| (B,) over the box. (The boxes of each
        joint are contracted together: matrix products instead of per-box copies of the
        coefficient sums.)"""
        n, B = self.n, joint.size
        Hqq, Hqt = np.empty((B, n, n)), np.empty((B, n))
        lips = np.empty(B)
        Htt = None if ss is None else np.empty(B)
        for i in np.unique(joint):
            sel = np.flatnonzero(joint == i)
            v, a, j = sv[sel], sa[sel], sj[sel]
            va = (v[:, :, None] * a[:, None, :]).reshape(-1, n * n)
            Hqq[sel] = self.Hg[i] + self.moving_hessian(i, a, v)
            Hqt[sel] = j @ self.Dm[i] + 2.0 * (va @ self.DG[i].reshape(n * n, n))
            ga = self.Gabs[i].reshape(n * n)
            lips[sel] = j @ self.Mabs[i] + 2.0 * (va @ ga) + fv[i] * a[:, i]
            if Htt is not None:
                aa = (a[:, :, None] * a[:, None, :]).reshape(-1, n * n)
                vj = (v[:, :, None] * j[:, None, :]).reshape(-1, n * n)
                Htt[sel] = (ss[sel] @ self.Mabs[i] + 2.0 * (aa @ ga) + 2.0 * (vj @ ga)
                            + fv[i] * j[:, i])
        return Hqq, Hqt, Htt, lips

    def moving_sums(self, i: int, acc: np.ndarray, vv: np.ndarray) -> tuple[np.ndarray, ...]:
        """For joint i, at times where q̈d = ``acc`` (P, n) and q̇dj q̇dk = ``vv`` (P, n * n):
        bounds over the region of |sum_j M_ij q̈dj + sum_jk Gamma_ijk q̇dj q̇dk| and of
        |G_i + the same| (P,) each, and a bound of their slope in time per unit of |dx/dt|
        (x = (q̈d, q̇d q̇d), (1 + n + n^2,)). Each mode's coefficients are combined before
        their modulus is taken, so the terms' cancellations within a mode count (the triangle
        inequality over j and k, as in ``Mabs`` and ``Gabs``, loses them); the modes left out
        (:data:`MOVING_SHARE`) add their own moduli."""
        coef, tail, total, _ = self._moving[i]
        x = np.concatenate((acc, vv), axis=1)
        absx = np.abs(x)
        moving = x @ coef[:, 1:].T
        left = absx @ tail[1:]
        # rounding: sums of at most a few 10^4 terms, each off by < 2^-53 relative, so 1e-9 of
        # the modes' moduli summed covers them
        guard = 1e-9 * (absx @ total[1:] + total[0])
        rest = np.abs(moving).sum(axis=1) + left + guard
        whole = np.abs(moving + coef[:, 0]).sum(axis=1) + left + tail[0] + guard
        return rest * UP, whole * UP, total * (1 + 1e-9)

    def combined_modes(self, i: int) -> tuple[np.ndarray, ...]:
        """Joint i's modes that :meth:`moving_sums` keeps: their mode vectors a (K, n) (the
        coordinates the spectrum does not vary get 0), whether each coordinate is revolute
        (n,), the coefficients of exp(i a.phi) over the revolute coordinates (K, 1 + n + n^2:
        G_i, M_ij, Gamma_ijk), and the left-out and total moduli per column."""
        coef, tail, total, rows = self._moving[i]
        idx = (np.array(list(itertools.product(*[range(s) for s in self.shape])))[rows]
               if self.shape else np.zeros((rows.size, 0), dtype=int))
        freq = np.array([0, 1, 2, -2, -1])
        modes = np.zeros((rows.size, self.n), dtype=int)
        revolute = np.zeros(self.n, dtype=bool)
        for a, k in enumerate(self.axes):
            modes[:, k] = freq[idx[:, a]] if self._rev[a] else idx[:, a]
            revolute[k] = self._rev[a]
        # the FFT's samples start at -pi: the coefficient of exp(i a.phi) is c_a (-1)^(a), per
        # revolute coordinate
        sign = np.where(modes[:, revolute].sum(axis=1) % 2 == 0, 1.0, -1.0)
        return modes, revolute, coef * sign[:, None], tail, total

    def moving_hessian(self, i: int, acc: np.ndarray, sv: np.ndarray) -> np.ndarray:
        """For joint i: sum_j Hm[i, j] acc_j + sum_jk HG[i, j, k] sv_j sv_k (B, n, n), a bound
        of |d^2 / dphi^2| of sum_j M_ij x_j + sum_jk Gamma_ijk y_j y_k when |x| <= acc and
        |y| <= sv (B, n)."""
        n = self.n
        vv = (sv[:, :, None] * sv[:, None, :]).reshape(-1, n * n)
        return (acc @ self.Hm[i].reshape(n, n * n)
                + vv @ self.HG[i].reshape(n * n, n * n)).reshape(-1, n, n)

    def third(self, joint: np.ndarray, sa: np.ndarray) -> np.ndarray:
        """Per box (its joint and the sups of |q̈d| over its time interval (B, n)): bounds of
        |d^3 tau / dphi_l dphi_k dphi_m| (B, n, n, n) over the box at any of its times:
        ``T3g + sum_j T3m[j] sup|q̈dj| + T3c`` (|q̇d| within the ``vmax`` of the spectrum)."""
        n = self.n
        out = np.empty((joint.size, n, n, n))
        for i in np.unique(joint):
            sel = np.flatnonzero(joint == i)
            out[sel] = (self.T3g[i] + self.T3c[i]
                        + (sa[sel] @ self.T3m[i].reshape(n, n**3)).reshape(-1, n, n, n))
        return out
