"""Gravity's torque on a joint from the lever of the bodies it carries, over boxes of q.

G_i = -g . (R a_i x L_i): L_i is the first moment of mass of the bodies joint i moves (its
subtree) about joint i's origin, in joint i's frame; it depends only on the coordinates of the
joints below i, and R, the rotation of that frame, only on i and the joints above. Over a box
of the coordinates below i, L_i lies in a ball, summed from the leaves up: each joint turns the
whole moment below it once (:func:`turn`, the ball that holds the arc a point sweeps). Hence
|G_i| <= |g| f_i (|a_i x c| + r) over the box, whatever the joints above do (f_i >= |g x a_i| /
|g|: 1 unless the structure fixes a_i's direction, :meth:`~boundtrack.analysis.chain.Chain.
gravity_factor`), and, with the joints above in a box too, |G_i| <= |g . u| + |g| r for the ball
(u, r) of R (a_i x L_i) (the moment carried up to the world through i and its ancestors).

:class:`Levers` evaluates both over batches of boxes; :func:`lever_sup` bounds max over the
region of |G_i| by a branch and bound over the coordinates below i alone (the dimensions above
drop out: for the Panda's shoulder five of seven), splitting each box along the coordinate whose
turn adds most to the ball's radius, until the bound is within rtol of the largest lever at a
box's centre. Tight where the joints above can point the lever along gravity (any arm over all
configurations; the Panda within its limits): the lever's largest value is then a torque the
arm attains. First order in the box's size, so it needs no derivatives.

Rounding: each turn adds 1e-15 of the arc's radius and 4e-15 of the centre's size to the ball's
radius (a few ulps of the terms a rotation sums), and the final bounds are multiplied by
:data:`~boundtrack.analysis.spectrum.UP`.
"""

from __future__ import annotations

import time as _time

import numpy as np

from ..model.robot import Robot
from .chain import Chain, parallel
from .spectrum import UP


def turn(c: np.ndarray, r: np.ndarray, axis: np.ndarray, cos: np.ndarray, sin: np.ndarray,
         delta: np.ndarray, sign: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A ball (centres (B, 3), radii (B,)) turned about ``axis`` by sign q, q within delta of
    theta (cos, sin of theta): the arc a point sweeps lies in the ball of centre
    c_par + cos(d') R c_perp and radius sin(d') |c_perp|, d' = min(delta, pi / 2) (the chord's
    midpoint ball; the circle's centre beyond pi / 2)."""
    along = c @ axis
    par = along[:, None] * axis
    perp = c - par
    turned = perp * cos[:, None] + (sign * sin)[:, None] * np.cross(axis, perp)
    half = np.minimum(delta, 0.5 * np.pi)
    size = np.linalg.norm(perp, axis=1)
    out = par + np.cos(half)[:, None] * turned
    return out, (r + np.sin(half) * size * (1 + 1e-15) + 4e-15 * np.linalg.norm(c, axis=1)) * UP


class Levers:
    """|G_i| over boxes of q (module doc), vectorized over boxes."""

    def __init__(self, ch: Chain, robot: Robot) -> None:
        model = ch.model
        self.ch, self.n = ch, robot.nv
        self.g = np.asarray(model.gravity.linear, dtype=float)
        self.gnorm = float(np.linalg.norm(self.g))
        self.ids = {ch.idx[j]: j for j in ch.idx}
        self.children = {j: [c for c in ch.idx if model.parents[c] == j] for j in ch.idx}
        self.mass = {j: ch.total_mass(j) for j in ch.idx}
        self.own = {j: float(model.inertias[j].mass) * np.asarray(model.inertias[j].lever)
                    for j in ch.idx}
        self.t = {j: np.asarray(model.jointPlacements[j].translation, dtype=float)
                  for j in ch.idx}
        self.P = {j: np.asarray(model.jointPlacements[j].rotation, dtype=float) for j in ch.idx}
        down = self.g / self.gnorm if self.gnorm > 0 else np.zeros(3)
        self.level = {j: bool(ch.revolute[j]) and (d := ch.direction_in(j, 0)) is not None
                      and self.gnorm > 0 and parallel(d, down) for j in ch.idx}
        self.factor = {j: ch.gravity_factor(j) for j in ch.idx}

    def below(self, i: int) -> np.ndarray:
        """The velocity indices of the joints below joint index i (its subtree, i excluded)."""
        j = self.ids[i]
        return np.array(sorted(self.ch.idx[c] for c in self.ch.subtree[j] if c != j
                               and c in self.ch.idx), dtype=int)

    def _moment(self, j: int, theta: np.ndarray, delta: np.ndarray,
                cs: dict[int, tuple[np.ndarray, np.ndarray]], parts: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """The ball of L_j (first moment of sub(j) about o_j, frame j), from the leaves up;
        ``parts`` (B, n), when given, gets each coordinate's share of the radius added."""
        ch = self.ch
        centre = np.broadcast_to(self.own[j], (theta.shape[0], 3)).copy()
        radius = np.zeros(theta.shape[0])
        for c in self.children[j]:
            lc, rc = self._moment(c, theta, delta, cs, parts)
            k = ch.idx[c]
            shift = np.broadcast_to(self.mass[c] * self.t[c], lc.shape)
            before = rc
            if ch.revolute[c]:
                lc, rc = turn(lc, rc, ch.axes[c], *cs[k], delta[:, k])
            else:
                axis = self.P[c] @ ch.axes[c]
                shift = shift + self.mass[c] * theta[:, k, None] * axis
                rc = rc + self.mass[c] * delta[:, k]
            if parts is not None:
                parts[:, k] += rc - before
            centre = centre + lc @ self.P[c].T + shift
            radius = radius + rc
        return centre, radius

    def lever(self, i: int, theta: np.ndarray, delta: np.ndarray,
              parts: np.ndarray | None = None) -> np.ndarray:
        """|g| f_i (|a_i x c| + r) >= |G_i| over the boxes theta +- delta (B, n) of the joints
        below i, whatever the others (revolute i; prismatic i: |g| f_i m_i) [N.m or N]."""
        ch = self.ch
        j = self.ids[i]
        if not ch.revolute[j]:
            return np.full(theta.shape[0], self.gnorm * self.factor[j] * self.mass[j]) * UP
        cs = {k: (np.cos(theta[:, k]), np.sin(theta[:, k])) for k in self.below(i)}
        lc, r = self._moment(j, theta, delta, cs, parts)
        u = np.cross(ch.axes[j], lc)
        return self.gnorm * self.factor[j] * (np.linalg.norm(u, axis=1) + r) * UP

    def bound(self, i: int, theta: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """sup over the boxes theta +- delta (B, n) [rad or m] of |G_i| [N.m or N]: the smaller
        of the lever and the ball of the moment carried up to the world."""
        ch = self.ch
        j = self.ids[i]
        cs = {k: (np.cos(theta[:, k]), np.sin(theta[:, k])) for k in range(self.n)}
        if ch.revolute[j]:
            lc, r = self._moment(j, theta, delta, cs)
            u = np.cross(ch.axes[j], lc)
            lever = self.gnorm * self.factor[j] * (np.linalg.norm(u, axis=1) + r)
        else:
            u = np.broadcast_to(self.mass[j] * ch.axes[j], (theta.shape[0], 3)).copy()
            r = np.zeros(theta.shape[0])
            lever = np.full(theta.shape[0], self.gnorm * self.factor[j] * self.mass[j])
        k = j
        while k != 0:
            if ch.revolute[k]:
                if self.level[k]:
                    u = turn(u, np.zeros_like(r), ch.axes[k], *cs[ch.idx[k]],
                             np.zeros_like(r))[0]
                else:
                    u, r = turn(u, r, ch.axes[k], *cs[ch.idx[k]], delta[:, ch.idx[k]])
            u = u @ self.P[k].T
            k = int(ch.model.parents[k])
        ball = np.abs(u @ self.g) + self.gnorm * r
        return np.minimum(lever, ball) * UP


def lever_sup(levers: Levers, i: int, lo: np.ndarray, hi: np.ndarray, *, rtol: float,
              time_limit: float, batch: int = 2048, max_boxes: int = 2_000_000
              ) -> tuple[float, float]:
    """(bound, best): bound >= max over q in the box [lo, hi] (n,) of |G_i| (module doc), and
    the largest lever found at a box's centre (the value the bound converges to, within rtol
    when the budget allows; ``time_limit`` [s] and ``max_boxes`` cap it, and the bound stays
    guaranteed: the largest upper bound of the boxes left)."""
    start = _time.perf_counter()
    n = levers.n
    axes = levers.below(i)
    mid = 0.5 * (lo + hi)
    zc = np.zeros((1, n))
    zw = np.zeros((1, n))
    zc[0, axes] = mid[axes]
    zw[0, axes] = np.maximum(hi - mid, mid - lo)[axes] * (1 + 1e-15) + 1e-300
    if axes.size == 0 or not levers.ch.revolute[levers.ids[i]]:
        value = float(levers.lever(i, zc, zw)[0])
        return value, value / UP

    def bound(c: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        parts = np.zeros_like(w)
        up = levers.lever(i, c, w, parts)
        at = levers.lever(i, c, np.zeros_like(w)) / UP  # the lever at the centre
        parts[w <= 0] = -1.0
        return up, at, np.argmax(parts, axis=1)

    up, best_v, split = bound(zc, zw)
    best, settled, boxes = float(best_v[0]), -np.inf, 1
    while up.size:
        done = up <= best * (1.0 + rtol)
        if done.any():
            settled = max(settled, float(up[done].max()))
            zc, zw, up, split = zc[~done], zw[~done], up[~done], split[~done]
        if not up.size or boxes >= max_boxes or _time.perf_counter() - start > time_limit:
            break
        take = np.argsort(-up)[:batch]
        keep = np.ones(up.size, dtype=bool)
        keep[take] = False
        rows = np.arange(take.size)
        k = split[take]
        half = zw[take, k] * 0.5
        cc, cw = np.repeat(zc[take], 2, axis=0), np.repeat(zw[take], 2, axis=0)
        kk, hh = np.repeat(k, 2), np.repeat(half, 2)
        r2 = np.arange(cc.shape[0])
        cc[r2, kk] += np.tile([-1.0, 1.0], rows.size) * hh
        cw[r2, kk] = hh + 2.3e-16 * np.abs(cc[r2, kk]) + 1e-300  # the halves cover the box
        cup, cat, csplit = bound(cc, cw)
        cup = np.minimum(cup, np.repeat(up[take], 2))  # a half lies inside its box
        best = max(best, float(cat.max()))
        boxes += cc.shape[0]
        zc, zw = np.vstack((zc[keep], cc)), np.vstack((zw[keep], cw))
        up, split = np.concatenate((up[keep], cup)), np.concatenate((split[keep], csplit))
    open_max = float(up.max()) if up.size else -np.inf
    return max(settled, open_max, best * UP), best
