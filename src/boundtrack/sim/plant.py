"""The plant step: Eq. (1) integrated over one control period with the torque held.

x = (q, q̇) of B >= 1 members ((n,) arrays for one, (B, n) for a batch) is advanced by
``substeps`` classical Runge-Kutta steps dt = h / substeps of
f(q, v) = (v, aba(q, v, tau - F_v v - F_c tanh(v / v_s))) (the dry term only for arms with
``<dynamics friction>``, see :mod:`boundtrack.model.dynamics`; Pinocchio's ABA in its WORLD
convention, the one
``abaInParallel`` computes, so one member alone and in a batch agree to the last bit):

    a1 = f(q, v);  q2 = q + dt/2 v;   v2 = v + dt/2 a1;  a2 = f(q2, v2)
    q3 = q + dt/2 v2;  v3 = v + dt/2 a2;  a3 = f(q3, v3)
    q4 = q + dt v3;    v4 = v + dt a3;    a4 = f(q4, v4)
    q <- q + dt/6 (v + 2 v2 + 2 v3 + v4);  v <- v + dt/6 (a1 + 2 a2 + 2 a3 + a4)

Continuous joints are integrated in their angle; Pinocchio receives (cos, sin).

The dry term's slope at rest, F_c / v_s, is a pole F_c / (v_s m) on a joint of effective inertia
m = 1 / (M^-1)_ii: RK4 follows it while dt F_c / (v_s m) <= 2.785 (its stability bound on the
negative real axis). Beyond it the joint chatters at about dt F_c / m and creeps faster than
v_s atanh(tau / F_c) (25 times at 44); far beyond it (a URDF's friction of 1e6 N.m) the chatter
throws the arm around. :func:`check_dry_friction` refuses such a run before it starts. Below
it, a period in which a joint comes near sticking (its speed within a few v_s, where the slope
is steep) is stepped again by ROS2, a second-order L-stable Rosenbrock method whose matrix holds
the friction's slope: RK4's substeps follow the arm's motion, ROS2 the sticking joint (the
xArm7's last joint, dt F_c / (v_s m) = 24 at its 30 substeps, chattered 0.07 rad off in 1.5 s).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from .._checks import MAX_SUBSTEPS
from ..errors import InputError
from ..model.dynamics import friction_torque, mass_matrix
from ..model.robot import Robot
from .groups import ModelGroups


class Plant:
    """The plants of B members (their robots share joints), stepped by :meth:`step`."""

    def __init__(self, robots: Sequence[Robot], period: float, substeps: int = 1, *,
                 num_threads: int = 1) -> None:
        robots = list(robots)
        if not robots:
            raise InputError("a plant needs at least one robot")
        self.robots, self.size = robots, len(robots)
        self.single = self.size == 1
        self.substeps = int(substeps)
        self.dt = float(period) / self.substeps
        fv = [r.friction for r in robots]
        self.friction_matrix = fv[0] if self.single else np.array(fv, dtype=float)
        self.num_threads = int(num_threads)
        self.groups: ModelGroups | None = None if self.single else ModelGroups(robots, num_threads)
        self.acceleration = self._single() if self.single else self._batched()
        self.period = float(period)
        # dry friction: which joints have it, and the speed under which they are near sticking
        self.has_coulomb = any(r.has_coulomb for r in robots)
        if self.has_coulomb:
            dry = [r.coulomb > 0.0 for r in robots]
            near = [NEAR_STICK * r.coulomb_velocity for r in robots]
            self._dry = dry[0] if self.single else np.array(dry)
            self._near = near[0] if self.single else np.array(near)[:, None]

    def _single(self) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
        robot = self.robots[0]
        model, data, fv = robot.model, robot.data, robot.friction
        friction = bool(np.any(fv != 0.0)) or robot.has_coulomb
        cfg = (lambda x: x) if robot.identity_chart else robot.configuration
        world, aba = pin.Convention.WORLD, pin.aba
        fc = robot.coulomb if robot.has_coulomb else None
        vs = robot.coulomb_velocity

        def f(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
            net = tau - friction_torque(fv, fc, vs, v) if friction else tau
            return aba(model, data, cfg(q), v, net, world)

        return f

    def _batched(self) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
        groups = self.groups
        chart, fv = self.robots[0], self.friction_matrix
        dry = any(r.has_coulomb for r in self.robots)
        fc = np.array([r.coulomb for r in self.robots], dtype=float) if dry else None
        vs = np.array([[r.coulomb_velocity] for r in self.robots], dtype=float)
        friction = bool(np.any(fv != 0.0)) or dry

        def f(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
            out = np.empty(q.shape)
            net = tau - friction_torque(fv, fc, vs, v) if friction else tau
            groups.aba(chart.configuration(q), v, net, out)
            return out

        return f

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) one control period later [rad, rad/s], ``tau`` [N.m] held (module doc).

        On an arm with dry friction, a member whose dry joint came near sticking in the period
        (|q̇| under :data:`NEAR_STICK` v_s, or q̇ changing sign, at a substep's end) where the
        substeps cannot follow the friction's slope (:func:`fine_substeps`) is stepped again
        from the period's start by :func:`rosenbrock`, alone: the same numbers in a batch and
        by itself."""
        if not self.has_coulomb:
            return self._integrate(q, v, tau, self.substeps, self.dt)[:2]
        if self.single:  # near sticking already: no RK4 pass to throw away
            start = self._sticking(v, v, self._dry, self._near)
            if start.any() and fine_substeps(self.robots[0], q, self.period,
                                             start) > self.substeps:
                return self._rosenbrock(0, q, v, tau)
        q1, v1, near = self._integrate(q, v, tau, self.substeps, self.dt, watch=True)
        if self.single:
            if near.any():
                q1, v1 = self._refine(0, q, v, tau, q1, v1, near)
            return q1, v1
        for i in np.flatnonzero(near.any(axis=1)):
            q1[i], v1[i] = self._refine(int(i), q[i], v[i], tau[i], q1[i], v1[i], near[i])
        return q1, v1

    def _refine(self, i: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray, q1: np.ndarray,
                v1: np.ndarray, near: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Member ``i``'s period from (q, v) again by :func:`rosenbrock` when its joints
        ``near`` sticking need more substeps than RK4's (:func:`fine_substeps`); else (q1,
        v1), the RK4 result."""
        if fine_substeps(self.robots[i], q, self.period, near) <= self.substeps:
            return q1, v1
        return self._rosenbrock(i, q, v, tau)

    def _rosenbrock(self, i: int, q: np.ndarray, v: np.ndarray, tau: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Member ``i``'s period from (q, v) by :func:`rosenbrock`."""
        steps = max(ROS_MIN_STEPS, -(-self.substeps // ROS_FACTOR))
        return rosenbrock(self.robots[i], q, v, tau, steps, self.period / steps)

    def _integrate(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, substeps: int,
                   dt: float, watch: bool = False
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``substeps`` RK4 steps of ``dt`` [s] (module doc); with ``watch``, also the dry
        joints of each member that came near sticking at a step's end (like ``v``)."""
        f = self.acceleration
        half, sixth = 0.5 * dt, dt / 6.0
        near: np.ndarray | None = None
        if watch:
            dry, slow = self._dry, self._near
            near = self._sticking(v, v, dry, slow)
        for _ in range(substeps):
            a1 = f(q, v, tau)
            q2 = q + half * v
            v2 = v + half * a1
            a2 = f(q2, v2, tau)
            q3 = q + half * v2
            v3 = v + half * a2
            a3 = f(q3, v3, tau)
            q4 = q + dt * v3
            v4 = v + dt * a3
            a4 = f(q4, v4, tau)
            q = q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v_next = v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            if watch:
                near = near | self._sticking(v, v_next, dry, slow)
            v = v_next
        return q, v, near

    @staticmethod
    def _sticking(v0: np.ndarray, v1: np.ndarray, dry: np.ndarray, slow: object) -> np.ndarray:
        """The dry joints near sticking between the velocities ``v0`` and ``v1``."""
        return ((np.abs(v1) < slow) | (v0 * v1 <= 0.0)) & dry


#: RK4's stability bound on the negative real axis: it follows a pole lambda while dt |lambda| is
#: at most this.
RK4_REAL_BOUND = 2.785
#: dt F_c / (v_s m) a run may reach: the catalog arms' light wrists reach 44 at their default
#: substeps (ROS2 takes their periods near sticking, where RK4 chattered); far beyond, RK4's
#: periods away from sticking no longer follow the friction's slope at NEAR_STICK v_s.
MAX_DRY_STIFFNESS = 100.0
#: dt F_c / (v_s m) the proposed substeps give: inside RK4's stability bound.
DRY_STIFFNESS_TARGET = 2.5
#: A dry joint is near sticking under this many v_s: above it the slope of F_c tanh(v / v_s) is
#: at most sech^2(3) = 1 % of F_c / v_s, which the coarse substeps follow (dt F_c / (v_s m) <=
#: MAX_DRY_STIFFNESS makes dt times the slope at most 0.99, inside RK4's stability bound).
NEAR_STICK = 3.0


#: RK4 substeps per step of the Rosenbrock method in a period near sticking (it takes the
#: friction's slope implicitly, so its steps need not follow it): on the xArm7's default run
#: (30 substeps) q is within 7.2e-6 rad of RK4 with 600 substeps over 1.5 s, where RK4's own 30
#: substeps chattered 0.066 rad away on joint 7.
ROS_FACTOR = 3
#: ROS2 steps per period near sticking, at least.
ROS_MIN_STEPS = 4
_GAMMA = 1.0 + 1.0 / np.sqrt(2.0)


def rosenbrock(robot: Robot, q: np.ndarray, v: np.ndarray, tau: np.ndarray, steps: int,
               dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` steps of ``dt`` [s] of ROS2 (a second-order, L-stable Rosenbrock W-method) on
    (q, q̇), ``tau`` held, with the friction's slope as its matrix: W = M + gamma dt D with
    D = diag(f_v + F_c sech^2(q̇ / v_s) / v_s), the stiff part of the friction."""
    model, data, cfg = robot.model, robot.data, robot.configuration
    fv, fc, vs = robot.friction, robot.coulomb, robot.coulomb_velocity
    world, aba = pin.Convention.WORLD, pin.aba

    def acc(qq: np.ndarray, vv: np.ndarray) -> np.ndarray:
        return aba(model, data, cfg(qq), vv, tau - friction_torque(fv, fc, vs, vv), world)

    for _ in range(steps):
        M = mass_matrix(robot, cfg(q))
        # sech^2 as 1 - tanh^2: cosh overflows (a warning) on a joint far above v_s
        W = M + np.diag(_GAMMA * dt * (fv + fc / vs * (1.0 - np.tanh(v / vs) ** 2)))
        k1q, k1v = v, np.linalg.solve(W, M @ acc(q, v))
        q2, v2 = q + dt * k1q, v + dt * k1v
        k2q = v2 - 2.0 * k1q
        k2v = np.linalg.solve(W, M @ (acc(q2, v2) - 2.0 * k1v))
        q = q + dt * (1.5 * k1q + 0.5 * k2q)
        v = v + dt * (1.5 * k1v + 0.5 * k2v)
    return q, v


def fine_substeps(robot: Robot, q: np.ndarray, period: float,
                  joints: np.ndarray | None = None) -> int:
    """RK4 steps per control period ``period`` [s] that follow ``robot``'s dry friction at its
    steepest from the angles ``q`` [rad or m]: dt F_c / (v_s m) <= :data:`DRY_STIFFNESS_TARGET`
    on every joint (or on the ``joints`` of a mask), at most :data:`MAX_SUBSTEPS`."""
    ratio, _ = dry_friction_stiffness(robot, np.asarray(q, dtype=float), float(period))
    worst = float(ratio.max() if joints is None else ratio[joints].max(initial=0.0))
    return int(min(MAX_SUBSTEPS, max(1, np.ceil(worst / DRY_STIFFNESS_TARGET))))


def dry_friction_stiffness(robot: Robot, q: np.ndarray, dt: float) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """Per joint, dt F_c / (v_s m) at the angles ``q`` [rad or m] for the RK4 step ``dt`` [s],
    and the effective inertia m = 1 / (M^-1)_ii [kg.m^2 or kg] it uses (module doc)."""
    m = 1.0 / np.diag(np.linalg.inv(mass_matrix(robot, robot.configuration(q))))
    return dt * robot.coulomb / (robot.coulomb_velocity * m), m


def check_dry_friction(robot: Robot, q0: np.ndarray, period: float, substeps: int,
                       who: str = "", substeps_key: str = "the experiment file's [sampled] "
                       "substeps, substeps= in Python", robot_table: str = "[robot]") -> None:
    """Refuse a run whose RK4 step cannot follow a joint's dry friction (module doc): an
    :class:`InputError` naming the joint, its F_c, the substeps that would follow it and the
    other fixes. ``q0`` [rad or m] is where the effective inertia is taken; ``who`` names a
    batch member; ``substeps_key`` and ``robot_table`` where the substeps and the locked joints
    are set."""
    if not robot.has_coulomb:
        return
    dt = float(period) / substeps
    ratio, m = dry_friction_stiffness(robot, np.asarray(q0, dtype=float), dt)
    bad = [i for i in np.argsort(-ratio) if ratio[i] > MAX_DRY_STIFFNESS]
    if not bad:
        return
    parts = []
    for i in bad:
        name, rev = robot.joint_names[i], bool(robot.revolute[i])
        force, mass = ("N.m", "kg.m^2") if rev else ("N", "kg")
        need = int(np.ceil(ratio[i] * substeps / DRY_STIFFNESS_TARGET))
        fc_max = DRY_STIFFNESS_TARGET * robot.coulomb_velocity * m[i] / dt
        steps = (f"substeps = {need} ({substeps_key})" if need <= MAX_SUBSTEPS else
                 f"more substeps cannot (it would need {need:.3g}, at most {MAX_SUBSTEPS})")
        parts.append(
            f"joint {name!r}: dry friction F_c = {robot.coulomb[i]:g} {force} on an effective "
            f"inertia m = {m[i]:.3g} {mass} gives dt F_c / (v_s m) = {ratio[i]:.3g} with the "
            f"RK4 step dt = {dt:.3g} s (v_s = {robot.coulomb_velocity:g} "
            f"{robot.velocity_units[i]}; at most {MAX_DRY_STIFFNESS:g}, and RK4 follows it "
            f"only up to {RK4_REAL_BOUND}): the joint would chatter at about dt F_c / m = "
            f"{ratio[i] * robot.coulomb_velocity:.3g} {robot.velocity_units[i]} instead of "
            f"sticking. Fix: {steps}; or lock the joint ({robot_table} locked_joints = "
            f"{{ {name} = ... }}); or lower its <dynamics friction> to at most {fc_max:.3g} "
            f"{force} at these substeps (load_urdf(..., coulomb={{{name!r}: ...}}))")
    raise InputError(f"{who}the plant cannot integrate its dry friction: " + "; ".join(parts))
