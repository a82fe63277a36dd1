"""The kinematic tree of an arm as the analytic bounds see it: axes, ancestors, masses, reaches.

Indices are Pinocchio joint ids (1 .. njoints - 1; 0 is the universe); body b is the one moved
by joint b. The reach ``R[(k, b)]`` bounds |p_b - o_k|, the distance from the origin of joint k
to the centre of mass of body b below it, for every configuration with each prismatic joint
inside its limits: the joint offsets along the chain, b's centre-of-mass lever, plus the stroke
max(|lower|, |upper|) [m] of each prismatic joint on the way (the triangle inequality).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..model.robot import Robot


@dataclass(frozen=True)
class Chain:
    """Structure and sizes of an arm's kinematic tree (module docstring)."""

    model: pin.Model
    #: Per joint id: the axis in the joint's own frame (3,), and whether it is revolute.
    axes: np.ndarray
    revolute: np.ndarray
    #: Joint id -> its velocity index; joint id -> ancestors (itself included); -> its subtree.
    idx: dict[int, int]
    ancestors: dict[int, set[int]]
    subtree: dict[int, list[int]]
    #: Per body: mass [kg], and the smallest and largest principal moment [kg.m^2] (nj, 2).
    mass: np.ndarray
    moments: np.ndarray
    #: R[(k, b)] >= |p_b - o_k| [m] for b in the subtree of k.
    R: dict[tuple[int, int], float]

    @property
    def njoints(self) -> int:
        return int(self.model.njoints)

    def total_mass(self, j: int) -> float:
        """Mass of the bodies joint j moves (its subtree) [kg]."""
        return float(sum(self.mass[b] for b in self.subtree[j]))

    def direction_in(self, i: int, up_to: int) -> np.ndarray | None:
        """a_i expressed in the moving frame of ancestor ``up_to`` (0: the world) if that is
        the same in every configuration (every revolute joint between them turns about a_i's
        direction), else None."""
        v = self.axes[i].copy()
        c = i
        while c != up_to:
            if c != i and self.revolute[c] and not parallel(v, self.axes[c]):
                return None
            v = self.model.jointPlacements[c].rotation @ v
            c = self.model.parents[c]
        return v

    def gravity_factor(self, i: int) -> float:
        """>= |g x a_i| / |g| (revolute i) or |g . a_i| / |g| (prismatic i): 1 unless a_i's
        direction in the world is fixed by the structure."""
        g = np.asarray(self.model.gravity.linear, dtype=float)
        gnorm = float(np.linalg.norm(g))
        d = self.direction_in(i, 0)
        if d is None or gnorm == 0.0:
            return 1.0
        if self.revolute[i]:
            return float(np.linalg.norm(np.cross(g, d))) / gnorm
        return abs(float(g @ d)) / gnorm


def parallel(u: np.ndarray, v: np.ndarray) -> bool:
    """True when the unit vectors ``u`` and ``v`` are parallel (to 1e-12)."""
    return bool(np.linalg.norm(np.cross(u, v)) < 1e-12)


def _axes(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """Per joint id: the axis in its own frame (3,) and whether it is revolute."""
    q0 = pin.neutral(model)
    axes = np.zeros((model.njoints, 3))
    revolute = np.zeros(model.njoints, dtype=bool)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        jd = jm.createData()
        jm.calc(jd, q0)
        S = np.array(jd.S).reshape(6)
        ang, lin = S[3:], S[:3]
        if np.linalg.norm(ang) > 1e-12:
            axes[j], revolute[j] = ang / np.linalg.norm(ang), True
        else:
            axes[j] = lin / np.linalg.norm(lin)
    return axes, revolute


def _ancestors(model: pin.Model, j: int) -> list[int]:
    out = []
    while j != 0:
        out.append(j)
        j = model.parents[j]
    return out  # j, parent, ..., root


def chain(robot: Robot) -> Chain:
    """The :class:`Chain` of ``robot``'s model (prismatic strokes from its position limits)."""
    model = robot.model
    nj = model.njoints
    axes, rev = _axes(model)
    idx = {j: model.joints[j].idx_v for j in range(1, nj)}
    anc = {j: set(_ancestors(model, j)) for j in range(1, nj)}  # includes j itself
    sub = {j: [b for b in range(1, nj) if j in anc[b]] for j in range(1, nj)}
    stroke = np.zeros(nj)
    for j in range(1, nj):
        if not rev[j]:
            i = idx[j]
            stroke[j] = max(abs(robot.lower[i]), abs(robot.upper[i]))
    mass = np.array([float(model.inertias[b].mass) for b in range(nj)])
    lever = np.array([float(np.linalg.norm(model.inertias[b].lever)) for b in range(nj)])
    lam = np.zeros((nj, 2))
    for b in range(1, nj):
        ev = np.linalg.eigvalsh(np.asarray(model.inertias[b].inertia))
        lam[b] = ev[0], ev[-1]
    offset = np.array([float(np.linalg.norm(model.jointPlacements[j].translation))
                       for j in range(nj)])

    def rho(k: int, b: int) -> float:
        """>= |p_b - o_k| for b in the subtree of k."""
        total = lever[b] + (stroke[b] if not rev[b] else 0.0)
        c = b
        while c != k:
            total += offset[c] + (stroke[model.parents[c]] if not rev[model.parents[c]]
                                  and model.parents[c] != k else 0.0)
            c = model.parents[c]
        return total + (stroke[k] if not rev[k] else 0.0)

    R = {(k, b): rho(k, b) for k in range(1, nj) for b in sub[k]}
    return Chain(model=model, axes=axes, revolute=rev, idx=idx, ancestors=anc, subtree=sub,
                 mass=mass, moments=lam, R=R)
