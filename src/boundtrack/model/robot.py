"""Robots from URDF: a Pinocchio model plus the actuator limits and friction boundtrack uses.

A :class:`Robot` holds Pinocchio's ``model``/``data`` and, per actuated joint (one per velocity
coordinate), the torque limit tau_iM [N.m] (from ``<limit effort>``), the viscous friction f_vi
[N.m.s/rad] (from ``<dynamics damping>``), position and velocity limits. Pinocchio parses damping
but its algorithms ignore it; boundtrack applies F_v itself (see :mod:`boundtrack.model.dynamics`).

Joint coordinates: boundtrack works with one angle (or displacement) per joint, ``theta`` in R^nv
[rad or m]. Continuous joints are stored by Pinocchio as (cos, sin) pairs (nq = 2, nv = 1);
:meth:`Robot.configuration` maps angles to Pinocchio's configuration and
:meth:`Robot.difference` takes errors with Pinocchio's configuration-space difference (wrapped into
(-pi, pi] for continuous joints), never plain subtraction.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._checks import joint_vector
from ..errors import ModelError, UnknownNameError

#: Shipped URDFs, by name (resolved in the installed package or the source tree).
SHIPPED_MODELS = {"direct_drive_2dof": "direct_drive_2dof.urdf"}


def models_dir() -> Path:
    """The folder of the URDFs boundtrack ships (package data, or the source tree's ``models/``)."""
    here = Path(__file__).resolve().parent.parent  # the boundtrack package folder
    for candidate in (here / "models", here.parent.parent / "models"):
        if (candidate / "direct_drive_2dof.urdf").is_file():
            return candidate
    raise ModelError(
        f"boundtrack's models folder was not found next to {here}; reinstall boundtrack"
    )


def model_path(name: str) -> Path:
    """Path of a shipped URDF by name, e.g. ``model_path("direct_drive_2dof")``."""
    if name not in SHIPPED_MODELS:
        raise UnknownNameError("shipped model", name, SHIPPED_MODELS)
    return models_dir() / SHIPPED_MODELS[name]


def as_joint_vector(
    values: object, names: list[str], what: str, unit: str, positive: bool = True
) -> np.ndarray:
    """A per-joint vector [``unit``] from a scalar, a sequence or a {joint: value} mapping, each
    value finite and > 0 (``positive``) or >= 0; problems raise :class:`ModelError`."""
    return joint_vector(values, names, what, unit, lower=0.0, strict=positive, error=ModelError)


@dataclass
class Robot:
    """A fixed-base arm: Pinocchio model and data, limits and friction per actuated joint."""

    model: pin.Model
    name: str
    source: str
    effort_limit: np.ndarray
    friction: np.ndarray
    joint_names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    continuous: np.ndarray
    visual_model: pin.GeometryModel | None = None
    package_dirs: list[str] = field(default_factory=list)
    locked_joints: dict[str, float] = field(default_factory=dict)
    #: Mimic joints of the URDF, all held fixed: {follower: (leader, multiplier, offset)}.
    mimic: dict[str, tuple[str, float, float]] = field(default_factory=dict)
    #: Unit of each locked joint's value ("rad" or "m").
    locked_units: dict[str, str] = field(default_factory=dict)
    #: Why a locked joint is locked, where it is not a mimic group's (e.g. "wheel: not part of
    #: the arm"); shown by :meth:`locked_labels`.
    lock_reasons: dict[str, str] = field(default_factory=dict)
    #: A reference posture (joint angles [rad or m]), e.g. from the arm's SRDF; None if unknown.
    home: np.ndarray | None = None
    #: Dry (Coulomb) friction F_c per joint [N.m or N] (``<dynamics friction>``); None: none.
    coulomb: np.ndarray | None = None
    #: v_s of the smooth Coulomb model F_c tanh(v / v_s) [rad/s or m/s] (see model.dynamics).
    coulomb_velocity: float = 0.01
    data: pin.Data = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.data = self.model.createData()
        self.coulomb = (np.zeros(self.model.nv) if self.coulomb is None
                        else np.asarray(self.coulomb, dtype=float))
        if not (np.isfinite(self.coulomb_velocity) and self.coulomb_velocity > 0):
            raise ModelError(f"{self.name}: the Coulomb smoothing velocity v_s must be a "
                             f"positive number [rad/s], got {self.coulomb_velocity!r}")
        # where each joint's coordinates start in q; continuous joints hold (cos, sin) there
        idx_q = np.array([self.model.joints[j].idx_q for j in self._joint_ids()], dtype=int)
        #: Start in q of the continuous joints' (cos, sin) pairs, and of the other joints' angle.
        self.iq_continuous, self.iq_other = idx_q[self.continuous], idx_q[~self.continuous]
        #: True when Pinocchio's q is the joint angles themselves (no continuous joint).
        self.identity_chart = self.model.nq == self.model.nv and not self.continuous.any()

    def __repr__(self) -> str:
        """One line: name, joints with their kinds, tau_M and where the model came from (not
        Pinocchio's model dump nor every array)."""
        joints = ", ".join(j if r else f"{j} (prismatic)"
                           for j, r in zip(self.joint_names, self.revolute))
        tau = " ".join(f"{x:g}" for x in self.effort_limit)
        extra = f", {len(self.locked_joints)} locked" if self.locked_joints else ""
        return (f"Robot({self.name!r}, {self.nv} DOF: {joints}{extra}; tau_M [{tau}] "
                f"{self.effort_label}; from {os.path.normpath(self.source)})")

    def _joint_ids(self) -> list[int]:
        return [self.model.getJointId(n) for n in self.joint_names]

    @property
    def nv(self) -> int:
        """Number of actuated joints (velocity coordinates)."""
        return int(self.model.nv)

    @property
    def has_coulomb(self) -> bool:
        """True when some joint has dry friction."""
        return bool(np.any(self.coulomb != 0.0))

    @property
    def has_continuous(self) -> bool:
        return bool(self.continuous.any())

    def configuration(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio configuration q (..., nq) of the joint angles ``theta`` (..., nv) [rad or m].

        One row or a batch of rows (B, nv): the same element-wise operations either way."""
        theta = np.asarray(theta, dtype=float)
        if self.identity_chart:
            return theta
        q = np.empty((*theta.shape[:-1], self.model.nq))
        q[..., self.iq_other] = theta[..., ~self.continuous]
        th = theta[..., self.continuous]
        q[..., self.iq_continuous] = np.cos(th)
        q[..., self.iq_continuous + 1] = np.sin(th)
        return q

    def angles(self, q: np.ndarray) -> np.ndarray:
        """Joint angles (nv) of a Pinocchio configuration ``q`` (nq); inverse of configuration()."""
        if self.identity_chart:
            return np.asarray(q, dtype=float)
        theta = np.empty(self.nv)
        theta[~self.continuous] = q[self.iq_other]
        theta[self.continuous] = np.arctan2(q[self.iq_continuous + 1], q[self.iq_continuous])
        return theta

    def difference(self, theta: np.ndarray, theta_d: np.ndarray) -> np.ndarray:
        """Error e = q_d (-) q (Eq. (8)) [rad or m], on one row or a batch of rows (B, nv).

        Plain subtraction, wrapped into [-pi, pi] on continuous joints: what Pinocchio's
        configuration-space difference gives there (up to rounding)."""
        e = np.subtract(theta_d, theta)
        if not self.identity_chart:
            d = e[..., self.continuous]
            e[..., self.continuous] = np.arctan2(np.sin(d), np.cos(d))
        return e

    @property
    def full_circle(self) -> np.ndarray:
        """Per joint: True when its range covers a whole turn (continuous, or revolute with
        upper - lower >= 2 pi), so every orientation of the joint is reachable."""
        out = np.array(self.continuous, dtype=bool).copy()
        for i, jid in enumerate(self._joint_ids()):
            if not out[i] and is_revolute_joint(self.model.joints[jid]):
                out[i] = self.upper[i] - self.lower[i] >= 2.0 * np.pi - 1e-9
        return out

    @property
    def revolute(self) -> np.ndarray:
        """Per joint: True for revolute and continuous joints, False for prismatic ones."""
        joints = self.model.joints
        return np.array([is_revolute_joint(joints[j]) for j in self._joint_ids()], dtype=bool)

    def _units(self, rotary: str, linear: str) -> list[str]:
        return [rotary if r else linear for r in self.revolute]

    @property
    def position_units(self) -> list[str]:
        """Per joint, the unit of its position: ``"rad"`` (revolute, continuous) or ``"m"``."""
        return self._units("rad", "m")

    @property
    def velocity_units(self) -> list[str]:
        """Per joint: ``"rad/s"`` or ``"m/s"`` (prismatic)."""
        return self._units("rad/s", "m/s")

    @property
    def effort_units(self) -> list[str]:
        """Per joint, the unit of its effort (torque or force): ``"N.m"`` or ``"N"``."""
        return self._units("N.m", "N")

    @property
    def friction_units(self) -> list[str]:
        """Per joint, the unit of its viscous friction: ``"N.m.s/rad"`` or ``"N.s/m"``."""
        return self._units("N.m.s/rad", "N.s/m")

    @property
    def effort_label(self) -> str:
        """The effort unit for a header over all joints: ``"N.m"``, ``"N"``, or e.g.
        ``"N.m; N on quill"`` when prismatic joints are mixed in."""
        prismatic = [j for j, r in zip(self.joint_names, self.revolute) if not r]
        if not prismatic:
            return "N.m"
        if len(prismatic) == self.nv:
            return "N"
        return f"N.m; N on {', '.join(prismatic)}"

    def default_posture(self) -> np.ndarray:
        """A posture inside the joint limits [rad or m]: :attr:`home` where it is inside them
        (a revolute joint's home angle shifted by whole turns if that brings it inside), else
        the middle of the joint's range, and 0 for full-circle joints."""
        finite = np.isfinite(self.lower) & np.isfinite(self.upper) & ~self.full_circle
        out = np.zeros(self.nv)
        out[finite] = 0.5 * (self.lower[finite] + self.upper[finite])
        if self.home is None:
            return out
        home = np.asarray(self.home, dtype=float).copy()
        if home.shape != out.shape:
            return out
        for i in np.flatnonzero(self.revolute):
            if home[i] < self.lower[i] or home[i] > self.upper[i]:
                turns = np.ceil((self.lower[i] - home[i]) / (2 * np.pi)) if np.isfinite(
                    self.lower[i]) else 0.0
                home[i] += 2 * np.pi * turns
        inside = (home >= self.lower) & (home <= self.upper)
        return np.where(inside, home, out)

    def describe(self) -> str:
        """One line per joint: name, effort limit, friction, position and velocity limits, each
        in the joint's unit; then the locked joints (mimic followers with their leader)."""
        rows = []
        units = zip(self.position_units, self.velocity_units, self.effort_units,
                    self.friction_units)
        for i, (j, (pos, vel, eff, fric)) in enumerate(zip(self.joint_names, units)):
            kind = (
                "continuous"
                if self.continuous[i]
                else f"[{self.lower[i]:.3f}, {self.upper[i]:.3f}] {pos}"
            )
            dry = f"f_c = {self.coulomb[i]:g} {eff}, " if self.coulomb[i] else ""
            rows.append(
                f"  {j}: tau_M = {self.effort_limit[i]:g} {eff}, "
                f"f_v = {self.friction[i]:g} {fric}, {dry}"
                f"{kind}, |qdot| <= {self.velocity_limit[i]:g} {vel}"
            )
        if self.locked_joints:
            rows.append("  locked: " + ", ".join(self.locked_labels()))
        return f"{self.name} ({self.nv} DOF, from {self.source})\n" + "\n".join(rows)

    def locked_labels(self) -> list[str]:
        """``"finger2 = 0.01 m (mimics finger1)"`` for each locked joint."""
        out = []
        for j, value in self.locked_joints.items():
            unit = self.locked_units.get(j, "rad or m")
            label = f"{j} = {value:g} {unit}"
            if j in self.mimic:
                leader, mult, off = self.mimic[j]
                label += f" (mimics {leader}: {mult:g} x {leader} + {off:g})"
            elif any(m[0] == j for m in self.mimic.values()):
                label += " (leads mimic joints, held with them)"
            elif j in self.lock_reasons:
                label += f" ({self.lock_reasons[j]})"
            out.append(label)
        return out


def is_revolute_joint(jmodel: pin.JointModel) -> bool:
    """True for revolute / continuous joints (Pinocchio short names JointModelR*), not prismatic."""
    return jmodel.shortname().startswith("JointModelR")


def joint_is_supported(jmodel: pin.JointModel) -> tuple[bool, bool]:
    """(supported, continuous) for a Pinocchio joint model: one velocity coordinate only."""
    if jmodel.nv != 1:
        return False, False
    return True, jmodel.nq == 2


def frame_id(model: pin.Model, name: str) -> int | None:
    """Id of the frame ``name`` (None when there is none): the link's frame where a fixed joint
    and its child link share the name (Pinocchio keeps both, and its own lookup refuses the
    name as ambiguous), else the first of that name."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or ids or [None])[0]
