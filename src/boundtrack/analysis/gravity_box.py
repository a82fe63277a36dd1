"""A guaranteed upper bound of |G_i(q)| over a box of joint coordinates (the joint limits).

Gravity on a revolute joint i is the moment of the weight of the bodies it carries about its
axis. In joint i's own frame, with gamma = R_i^T g the gravity vector there and
L_i = sum_b m_b (p_b - o_i) the first moment of mass of the bodies below i about its origin o_i,

    G_i = -g . (a_i x M_i (c_i - o_i)) = -gamma . (a_i x L_i),
    |G_i| <= |gamma x a_i| |a_i x L_i| <= |g| f_i |a_i x L_i(q below i)|,

where f_i = |g x a_i| / |g| when a_i's direction in the world is fixed by the structure, else 1
(:meth:`~boundtrack.analysis.chain.Chain.gravity_factor`), and L_i, in frame i, depends only on
the joints below i. So the bound over the box is |g| f_i times the largest distance-weighted mass
|a_i x L_i| the joints below i can reach inside their limits: the lever arm of the carried mass.
(The all-configuration bound of :func:`~boundtrack.analysis.certificate.model_bounds` sums chain
lengths instead, which counts offsets along the axis too.) A prismatic joint keeps its
all-configuration bound, M_i |g . a_i| <= M_i |g| f_i, which does not depend on the joints below.

The largest |a_i x L_i| over the box is bounded by branch and bound with ball arithmetic: over a
box of centre theta and half-widths delta, L_j (in frame j) lies in a ball (centre, radius)
computed from the leaves up,

    L_j = m_j r_j + sum over children c [M_c t_c + P_c Rot(a_c, q_c) L_c]   (revolute c),
    L_j = m_j r_j + sum over children c [M_c (t_c + P_c a_c q_c) + P_c L_c]  (prismatic c),

(r_j body j's centre of mass, t_c and P_c the child's placement, M_c the mass below c): turning
a ball of centre m and radius rho by q_c in [theta_c - delta_c, theta_c + delta_c] stays in the
ball of centre P_c Rot(a_c, theta_c) m and radius rho + 2 |m_perp| sin(min(delta_c, pi) / 2)
(m_perp the part of m across the axis); sliding adds M_c delta_c. The ball's centre is L_j at
theta itself (exact), so |a_i x centre| is a value the arm attains and |a_i x centre| + radius
bounds the whole box. The box with the largest bound is split in half along the joint that
widens its ball most, until that bound is within ``rtol`` of the largest value found or
``max_boxes`` boxes were evaluated. The result is never below the true maximum whatever the
budget (a box is dropped only when its bound is at most an attained value).
"""

from __future__ import annotations

import heapq
import weakref
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..model.robot import Robot
from .chain import Chain, chain, parallel

#: Relative gap between the bound and the largest value found at which a joint is done.
RTOL = 1e-2
#: Boxes evaluated per joint at most (the bound stays guaranteed when the budget runs out).
MAX_BOXES = 2000


@dataclass(frozen=True)
class BoxBound:
    """|G_i(q)| <= ``bound`` [N.m or N] for every q in [``lower``, ``upper``] [rad or m];
    ``attained``: a value of |g| f_i |a_i x L_i| reached in the box (for a revolute joint whose
    axis can be horizontal, the true maximum of |G_i| lies between it and the bound when q_i can
    turn the carried mass level); ``boxes``: boxes evaluated per joint."""

    bound: np.ndarray
    attained: np.ndarray
    boxes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two 3-vectors (np.cross costs ~10x more on one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _turn(a: np.ndarray, angle: float, x: np.ndarray) -> np.ndarray:
    """Rot(a, angle) x (Rodrigues), a a unit axis."""
    c, s = np.cos(angle), np.sin(angle)
    return x * c + _cross(a, x) * s + a * (a @ x) * (1.0 - c)


class _Levers:
    """Ball enclosures of L_j over boxes (module doc), for the subtree of one joint."""

    def __init__(self, ch: Chain, top: int) -> None:
        model = ch.model
        self.ch = ch
        self.top = top
        self.order = sorted(ch.subtree[top], reverse=True)  # children before parents
        self.children = {j: [c for c in ch.subtree[top] if model.parents[c] == j]
                         for j in self.order}
        self.own = {j: float(model.inertias[j].mass) * np.asarray(model.inertias[j].lever)
                    for j in self.order}
        self.total = {j: float(sum(ch.mass[b] for b in ch.subtree[j])) for j in self.order}
        self.t = {j: np.asarray(model.jointPlacements[j].translation) for j in self.order}
        self.P = {j: np.asarray(model.jointPlacements[j].rotation) for j in self.order}

    def ball(self, theta: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """(centre, radius) of the ball holding L_top over the box, and how much each joint
        (by velocity index) widened it."""
        ch = self.ch
        share = np.zeros(theta.size)
        centre: dict[int, np.ndarray] = {}
        radius: dict[int, float] = {}
        for j in self.order:
            m, r = self.own[j].copy(), 0.0
            for c in self.children[j]:
                k, a = ch.idx[c], ch.axes[c]
                mc, rc = centre[c], radius[c]
                if ch.revolute[c]:
                    perp = float(np.linalg.norm(mc - a * (a @ mc)))
                    grow = 2.0 * perp * np.sin(0.5 * min(float(delta[k]), np.pi))
                    m += self.total[c] * self.t[c] + self.P[c] @ _turn(a, float(theta[k]), mc)
                else:
                    grow = self.total[c] * float(delta[k])
                    slide = self.t[c] + self.P[c] @ a * float(theta[k])
                    m += self.total[c] * slide + self.P[c] @ mc
                share[k] += grow
                r += rc + grow
            centre[j], radius[j] = m, r
        return centre[self.top], radius[self.top], share


class _Gravity:
    """Ball bounds of G_i over boxes for one joint i (module doc): the lever L_i of the bodies
    below it, then the moment u = a_i x L_i (M_i a_i for a prismatic i) carried up through q_i
    and the joints above to the world, where G_i = -g . u."""

    def __init__(self, ch: Chain, joint: int) -> None:
        self.ch, self.joint = ch, joint
        self.levers = _Levers(ch, joint) if ch.revolute[joint] else None
        self.path = []  # joint i, its parent, ..., the root joint
        j = joint
        while j != 0:
            self.path.append(j)
            j = ch.model.parents[j]
        self.g = np.asarray(ch.model.gravity.linear, dtype=float)
        self.gnorm = float(np.linalg.norm(self.g))
        # joints turning about the vertical (a structurally fixed direction parallel to g) do
        # not change g . u
        self.level = {j: ch.revolute[j] and _vertical(ch, j, self.g) for j in self.path}
        self.scale = self.gnorm * ch.gravity_factor(joint)  # of the lever-arm bound
        self.mass = ch.total_mass(joint)

    def evaluate(self, theta: np.ndarray, delta: np.ndarray) -> tuple[float, float, np.ndarray]:
        """(|G_i| at theta, a bound of |G_i| over the box, each joint's share of the bound)."""
        ch, i = self.ch, self.joint
        a = ch.axes[i]
        if self.levers is not None:
            centre, radius, share = self.levers.ball(theta, delta)
            u = _cross(a, centre)
            lever_bound = self.scale * (float(np.linalg.norm(u)) + radius)
        else:
            u, radius, share = self.mass * a, 0.0, np.zeros(theta.size)
            lever_bound = self.scale * self.mass
        low = share.copy()
        for j in self.path:
            k = ch.idx[j]
            if ch.revolute[j]:
                aj = ch.axes[j]
                if not self.level[j]:
                    perp = float(np.linalg.norm(u - aj * (aj @ u)))
                    grow = 2.0 * perp * np.sin(0.5 * min(float(delta[k]), np.pi))
                    share[k] += grow
                    radius += grow
                u = _turn(aj, float(theta[k]), u)
            u = np.asarray(ch.model.jointPlacements[j].rotation) @ u
        value = abs(float(self.g @ u))
        ball_bound = value + self.gnorm * radius
        if lever_bound < ball_bound:
            return value, lever_bound, low
        return value, ball_bound, share


def _vertical(ch: Chain, j: int, g: np.ndarray) -> bool:
    d = ch.direction_in(j, 0)
    return d is not None and float(np.linalg.norm(g)) > 0 and parallel(d, g / np.linalg.norm(g))


def gravity_bound_in_box(
    robot: Robot,
    lower: np.ndarray,
    upper: np.ndarray,
    ch: Chain | None = None,
    *,
    rtol: float = RTOL,
    max_boxes: int = MAX_BOXES,
) -> BoxBound:
    """Per joint, a guaranteed upper bound of |G_i(q)| over the box [lower, upper] of joint
    coordinates [rad or m] (module doc). Continuous joints take a box of their angle too."""
    ch = ch or chain(robot)
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    n = robot.nv
    # rounding: 1e-12 relative, and 1e-12 m of lever on the arm's whole weight
    gnorm = float(np.linalg.norm(np.asarray(robot.model.gravity.linear, dtype=float)))
    slack = 1e-12 * gnorm * float(np.sum(ch.mass))
    bound, boxes = np.zeros(n), np.zeros(n, dtype=int)
    found = largest_found(robot, lo, hi)
    for j in range(1, ch.njoints):
        i = ch.idx[j]
        top, found[i], count = _branch_and_bound(_Gravity(ch, j), lo, hi, rtol, max_boxes,
                                                 float(found[i]))
        bound[i], boxes[i] = top * (1.0 + 1e-12) + slack, count
    return BoxBound(bound=bound, attained=found, boxes=boxes, lower=lo, upper=hi)


#: robot id -> (weak reference to the robot, key of its model and box, bound): the last bound
#: per robot, reused while its masses, geometry, gravity and box are the same.
_CACHE: dict[int, tuple[weakref.ref, bytes, BoxBound]] = {}


def cached_gravity_bound(robot: Robot, lower: np.ndarray, upper: np.ndarray,
                         ch: Chain | None = None) -> BoxBound:
    """:func:`gravity_bound_in_box`, computed once per robot and box (a certificate, the
    default gains and the track plots all ask for the same one)."""
    model = robot.model
    key = np.concatenate(
        [np.asarray(lower, float), np.asarray(upper, float), np.asarray(model.gravity.linear)]
        + [np.asarray(I.toDynamicParameters()).ravel() for I in model.inertias]
        + [np.asarray(M.homogeneous).ravel() for M in model.jointPlacements]
    ).tobytes()
    hit = _CACHE.get(id(robot))
    if hit is not None and hit[0]() is robot and hit[1] == key:
        return hit[2]
    result = gravity_bound_in_box(robot, lower, upper, ch)
    ident = id(robot)
    _CACHE[ident] = (weakref.ref(robot, lambda _: _CACHE.pop(ident, None)), key, result)
    return result


def largest_found(robot: Robot, lo: np.ndarray, hi: np.ndarray, samples: int = 64,
                  starts: int = 2, steps: int = 40, seed: int = 0) -> np.ndarray:
    """Per joint, the largest |G_i| found in the box [lo, hi]: at ``samples`` random points, then
    by projected gradient ascent (Pinocchio's exact gradient, ``steps`` steps) from the best
    ``starts`` of them. Values the arm attains: lower bounds of the maxima, which let the
    branch and bound drop boxes early."""
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(seed)
    thetas = np.vstack((0.5 * (lo + hi), rng.uniform(lo, hi, size=(samples, robot.nv))))
    G = np.array([pin.computeGeneralizedGravity(model, data, robot.configuration(th))
                  for th in thetas])
    best = np.max(np.abs(G), axis=0)
    width = float(np.max(hi - lo)) if robot.nv else 0.0
    for i in range(robot.nv):
        if best[i] == 0.0:
            continue
        for s in np.argsort(np.abs(G[:, i]))[::-1][:starts]:
            x, value, step = thetas[s], abs(float(G[s, i])), 0.1 * width
            for _ in range(steps):
                q = robot.configuration(x)
                gi = float(pin.computeGeneralizedGravity(model, data, q)[i])
                grad = np.sign(gi) * np.array(
                    pin.computeGeneralizedGravityDerivatives(model, data, q))[i]
                top = float(np.max(np.abs(grad)))
                if top == 0.0:
                    break
                trial = np.clip(x + step * grad / top, lo, hi)
                got = abs(float(pin.computeGeneralizedGravity(
                    model, data, robot.configuration(trial))[i]))
                if got > value:
                    x, value, step = trial, got, 1.5 * step
                else:
                    step *= 0.5
            best[i] = max(best[i], value)
    return best


def _branch_and_bound(grav: _Gravity, lo: np.ndarray, hi: np.ndarray, rtol: float,
                      max_boxes: int, found: float = 0.0) -> tuple[float, float, int]:
    """(bound, largest |G_i| found, boxes evaluated) over the box [lo, hi] (module doc);
    ``found``: a value |G_i| attains in the box, found beforehand."""
    theta, delta = 0.5 * (lo + hi), 0.5 * (hi - lo)
    best, upper, share = grav.evaluate(theta, delta)
    best = max(best, found)
    heap = [(-upper, 0, theta, delta, share)]
    count = 1
    while heap:
        top = -heap[0][0]
        if top <= best * (1.0 + rtol) + 1e-12 or count >= max_boxes:
            return top, best, count
        _, _, th, de, share = heapq.heappop(heap)
        k = int(np.argmax(share))
        half = de.copy()
        half[k] *= 0.5
        for sign in (-1.0, 1.0):
            th2 = th.copy()
            th2[k] += sign * half[k]
            value, up, share2 = grav.evaluate(th2, half)
            count += 1
            best = max(best, value)
            if up > best:  # else the box holds nothing above a value G_i attains: dropped
                heapq.heappush(heap, (-up, count, th2, half, share2))
    return best, best, count
