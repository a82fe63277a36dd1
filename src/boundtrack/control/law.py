"""The generalized bounded-input tracking law, Eq. (14), and its named instances.

    tau = M q̈d + C(q, q̇d) q̇d + G + F_v q̇d + K_p Sat(e, K_e) + K_d Sat(xi, K_xi)      (14)

with xi from the linear filter (Eqs. (11)-(13)). By property iii) each joint's torque obeys the
strict bound |tau_i| <= |feedforward_i| + (k_pi + k_di) p, whatever e and xi are (Eq. (15)).

Named instances (:data:`CONTROLLERS`):

========================  ==========  ==================  ===========================
name                      sat         error gains         source
========================  ==========  ==================  ===========================
``liu_zhu``               atan        K_e, K_xi >= 1      Eq. (38)
``msc``                   atan        K_e = K_xi = I      Eq. (40), Moreno-V. et al. 2008a
``loria_ortega``          linear      (none)              Eq. (39), unbounded
``loria_nijmeijer``       tanh        K_e = K_xi = I      Loria & Nijmeijer 1998
``moreno_valenzuela``     tanh        K_e, K_xi >= 1      Moreno-V. et al. 2008b
========================  ==========  ==================  ===========================

``loria_ortega`` is also the PD+ baseline (see :mod:`boundtrack.control.baselines`). The
baselines users would pick instead of a bounded law, ``computed_torque`` and
``saturated_pd_gravity``, are registered in the same table by that module, each with the
:class:`TrackingController` subclass that computes it (:attr:`ControllerSpec.controller_class`).

Eq. (40) prints ``K_xi Atan(zeta, I)``; with K_xi = I fixed by the same equation this can only mean
the derivative gain K_d, which is how it is read here (the paper compares "the same proportional
and derivative gains").
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from .._checks import joint_vector, units_text
from ..errors import GainError, InputError
from ..model.dynamics import feedforward, feedforward_many
from ..model.robot import Robot
from ..registry import Registry
from .filter import LinearFilter
from .saturation import Saturation, get_saturation

#: Gain name -> (meaning, unit) used in messages and metadata: the units of Eq. (14). A
#: controller reading a gain in another unit says so in its spec (:meth:`ControllerSpec.gain_unit`):
#: ``computed_torque`` reads K_p [1/s^2] and K_d [1/s].
GAIN_UNITS = {
    "kp": ("proportional gain K_p", "N.m"),
    "kd": ("derivative gain K_d", "N.m"),
    "ke": ("error gain K_e", "1/rad"),
    "kxi": ("error gain K_xi", "s/rad"),
    "u": ("filter gain U", "1/s"),
}


def _gain_error(key: str):  # type: ignore[no-untyped-def]
    """Errors of the per-joint reader for gain ``key``: ``gain kp (joint 'j'): <meaning> ...``."""
    meaning = GAIN_UNITS[key][0]

    def error(problem: str, joint: str | None) -> GainError:
        return GainError(key, problem if joint is None else f"{meaning} {problem}", joint)

    return error


@dataclass(frozen=True)
class Gains:
    """Per-joint gains of Eq. (14) and the filter, each an (n,) array: K_p, K_d [N.m], K_e
    [1/rad] and K_xi [s/rad] (>= 1), U [1/s] (:data:`GAIN_UNITS`)."""

    kp: np.ndarray
    kd: np.ndarray
    ke: np.ndarray
    kxi: np.ndarray
    u: np.ndarray
    joint_names: list[str] = field(default_factory=list)

    @classmethod
    def for_robot(
        cls,
        robot: Robot | list[str],
        *,
        kp: object,
        kd: object,
        ke: object = 1.0,
        kxi: object = 1.0,
        u: object = 500.0,
    ) -> Gains:
        """Validated gains: scalars broadcast, lists or {joint: value} maps, one value per joint."""
        joints = robot.joint_names if isinstance(robot, Robot) else list(robot)
        vals = {}
        for key, value in dict(kp=kp, kd=kd, ke=ke, kxi=kxi, u=u).items():
            sigma = key in ("ke", "kxi")  # the error gains: sigma >= 1; the others > 0
            vals[key] = joint_vector(
                value, joints, f"gain {key}", GAIN_UNITS[key][1], lower=1.0 if sigma else 0.0,
                strict=not sigma, error=_gain_error(key),
                why=" (sigma >= 1, the paper's condition)" if sigma else "",
            )
        return cls(joint_names=list(joints), **vals)

    def scaled(self, **factors: float) -> Gains:
        """A copy with some gains multiplied by factors, e.g. ``gains.scaled(kp=10, kd=10)``."""
        vals = {k: getattr(self, k) * factors.get(k, 1.0) for k in GAIN_UNITS}
        return Gains.for_robot(self.joint_names, **vals)

    def to_dict(self) -> dict[str, list[float]]:
        return {k: [float(x) for x in getattr(self, k)] for k in GAIN_UNITS}


def check_controller(controller: object, what: str) -> None:
    """Raise InputError unless ``controller`` is a :class:`TrackingController` (what
    ``what``, e.g. "certify", takes: a robot or gains alone are not one)."""
    if not isinstance(controller, TrackingController):
        raise InputError(
            f"{what} takes a controller, not a {type(controller).__name__}: make one with "
            "boundtrack.make_controller(name, robot, gains), e.g. name 'liu_zhu'")


def gains_for(robot: Robot, gains: Gains) -> Gains:
    """``gains`` checked for ``robot`` as :meth:`Gains.for_robot` checks them (one finite value
    per joint, scalars broadcast, K_p, K_d, U > 0 and K_e, K_xi >= 1), whoever made them: a
    ``Gains(...)`` built directly is checked when a controller takes it, not when a simulation
    trips over it. Gains named for other joints are refused."""
    if gains.joint_names and list(gains.joint_names) != robot.joint_names:
        raise GainError(
            "joints",
            f"gains are for joints {gains.joint_names}, the robot has {robot.joint_names}",
        )
    return Gains.for_robot(robot, **{k: getattr(gains, k) for k in GAIN_UNITS})


@dataclass(frozen=True)
class ControllerSpec:
    """A named controller: its saturation, whether it fixes the error gains, and the class that
    computes it.

    ``controller_class`` is a :class:`TrackingController` subclass overriding the law (a
    baseline of :mod:`boundtrack.control.baselines`, or your own); None means
    :class:`TrackingController`, i.e. an instance of Eq. (14). ``gain_units`` overrides the
    units of :data:`GAIN_UNITS` for the gains the class reads differently (computed torque's
    K_p [1/s^2] and K_d [1/s], say).
    """

    name: str
    saturation: str
    fixed_error_gain: bool
    equation: str
    description: str
    controller_class: type | None = None
    gain_units: tuple[tuple[str, str], ...] = ()

    @property
    def cls(self) -> type:
        """The class :func:`make_controller` builds: ``controller_class`` or TrackingController."""
        return self.controller_class or TrackingController

    def gain_unit(self, key: str) -> str:
        """The unit of gain ``key`` ("kp", "kd", ...) for this controller."""
        return dict(self.gain_units).get(key, GAIN_UNITS[key][1])


def _check_controller(name: str, spec: ControllerSpec) -> None:
    """A registered controller: a spec under its own name whose saturation is registered, whose
    class is a TrackingController and whose gain units name known gains."""
    if not isinstance(spec, ControllerSpec) or spec.name != name:
        raise InputError(f"controller {name!r}: register a ControllerSpec whose name is {name!r}")
    get_saturation(spec.saturation)  # an unknown saturation names the known ones
    cls = spec.controller_class
    if cls is not None and not (isinstance(cls, type) and issubclass(cls, TrackingController)):
        raise InputError(f"controller {name!r}: controller_class must be a subclass of "
                         f"boundtrack.TrackingController, got {cls!r}")
    unknown = [k for k, _ in spec.gain_units if k not in GAIN_UNITS]
    if unknown:
        raise InputError(f"controller {name!r}: gain_units names unknown gains {unknown}; "
                         f"valid: {', '.join(GAIN_UNITS)}")


#: The named instances of Eq. (14) (the table of the module docstring).
CONTROLLERS: Registry[ControllerSpec] = Registry(
    "controller",
    (
        (s.name, s)
        for s in (
            ControllerSpec(
                "liu_zhu", "atan", False, "Eq. (38)", "arctan with error gains K_e, K_xi"
            ),
            ControllerSpec("msc", "atan", True, "Eq. (40)", "arctan, K_e = K_xi = I (M-S-C's)"),
            ControllerSpec(
                "loria_ortega", "linear", True, "Eq. (39)", "linear PD+, unbounded (L-O's)"
            ),
            ControllerSpec(
                "loria_nijmeijer", "tanh", True, "Loria & Nijmeijer (1998)", "tanh, sigma = 1"
            ),
            ControllerSpec(
                "moreno_valenzuela", "tanh", False, "Moreno-Valenzuela et al. (2008b)",
                "tanh(sigma x)",
            ),
        )
    ),
    check=_check_controller,
)


def get_controller_spec(name: str) -> ControllerSpec:
    """The spec of the named instance ``name`` of Eq. (14) (see :data:`CONTROLLERS`)."""
    return CONTROLLERS.get(name)


def bounded_feedback(
    sat: Saturation,
    kp: np.ndarray,
    kd: np.ndarray,
    ke: np.ndarray,
    kxi: np.ndarray,
    e: np.ndarray,
    xi: np.ndarray,
) -> np.ndarray:
    """K_p Sat(e, K_e) + K_d Sat(xi, K_xi) [N.m], element-wise on (n,) or (B, n) arrays.

    The feedback of Eq. (14), written once: :meth:`TrackingController.feedback` and every
    simulator's tick (:mod:`boundtrack.sim.tick`) evaluate it with these operations."""
    return kp * sat.func(e, ke) + kd * sat.func(xi, kxi)


#: The methods that define the law; a subclass overriding one is run through its own code.
LAW_METHODS = ("torque", "torque_many", "feedback")


class TrackingController:
    """Eq. (14) for one robot: feedforward by RNEA plus saturated feedback on e and xi.

    Subclass it to program your own law: override :meth:`torque` (one state) and/or
    :meth:`torque_many` (rows of states) or :meth:`feedback`. Every simulator (continuous,
    sampled, batched) detects the override when it is built and calls your method, so a run
    records the torque your law applied; a result that is not one finite torque per joint
    [N.m, N on a prismatic joint] stops the run naming your class.

    Arguments of the law: ``q`` the Pinocchio configuration (nq,) (the joint angles [rad] on an
    arm without continuous joints), ``e`` = q_d - q [rad] and ``xi`` the filter output [rad/s]
    (n,), ``qd_dot`` [rad/s] and ``qd_ddot`` [rad/s^2] (n,); :meth:`torque_many` gets (B, ...)
    rows of each.
    """

    #: Whether :func:`~boundtrack.analysis.certificate.certify` may bound this class's torque by
    #: Eq. (15): |tau_i| <= |M_i q̈d + C_i(q, q̇d) q̇d + G_i + f_vi q̇di| + feedback_bound_i,
    #: whatever q, e and xi. It holds for Eq. (14) itself; a subclass that overrides the law
    #: (:attr:`overrides_law`) is refused by ``certify`` unless it sets this to True (and, if its
    #: feedback differs, overrides :attr:`feedback_bound`).
    bounded_by_eq15: bool = False
    #: True for a law whose feedforward is G(q) alone (no M q̈d, C q̇d or F_v q̇d): ``certify``
    #: then bounds that part by the gravity bound alone, which a bound of the whole of Eq. (14)'s
    #: feedforward does not replace (the tight one can lie below max |G_i|).
    gravity_feedforward: bool = False

    def __init__(
        self,
        robot: Robot,
        gains: Gains,
        saturation: str | Saturation = "atan",
        name: str = "custom",
        *,
        compensate_coulomb: bool = False,
    ) -> None:
        gains = gains_for(robot, gains)
        self.robot = robot
        self.gains = gains
        self.saturation = get_saturation(saturation)
        self.name = name
        self.filter = LinearFilter(gains.u)
        #: Add the believed dry friction F_c tanh(q̇d / v_s) to the feedforward (an extension of
        #: Eq. (14)'s F_v q̇d for arms with ``<dynamics friction>``; off by default).
        self.compensate_coulomb = bool(compensate_coulomb)

    def __repr__(self) -> str:
        coulomb = ", compensate_coulomb=True" if self.compensate_coulomb else ""
        return (f"{type(self).__qualname__}(name={self.name!r}, robot={self.robot.name!r}, "
                f"saturation={self.saturation.name!r}{coulomb})")

    @property
    def overrides_law(self) -> bool:
        """True when this object's class changes :data:`LAW_METHODS` (a user's own law)."""
        cls = type(self)
        return any(getattr(cls, m) is not getattr(TrackingController, m) for m in LAW_METHODS)

    def replaced(self, *, robot: Robot | None = None, gains: Gains | None = None
                 ) -> TrackingController:
        """A shallow copy with another believed model and/or other gains (same class and
        saturation), e.g. one member of a batch."""
        robot = self.robot if robot is None else robot
        if gains is not None or robot.joint_names != self.robot.joint_names:
            gains = gains_for(robot, self.gains if gains is None else gains)
        else:  # checked when this controller took them, for joints of the same names
            gains = self.gains
        other = copy.copy(self)
        other.robot, other.gains, other.filter = robot, gains, LinearFilter(gains.u)
        return other

    def feedback(self, e: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """K_p Sat(e, K_e) + K_d Sat(xi, K_xi) [N.m] (:func:`bounded_feedback`)."""
        g = self.gains
        return bounded_feedback(self.saturation, g.kp, g.kd, g.ke, g.kxi, e, xi)

    def torque(
        self, q: np.ndarray, e: np.ndarray, xi: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray
    ) -> np.ndarray:
        """Eq. (14) at configuration ``q`` [N.m]."""
        return feedforward(self.robot, q, qd_dot, qd_ddot, coulomb=self.compensate_coulomb) + (
            self._feedback_of(e, xi))

    def torque_many(
        self, q: np.ndarray, e: np.ndarray, xi: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray
    ) -> np.ndarray:
        """:meth:`torque` for each row of the arguments (one batched RNEA call) [N.m].

        A subclass that overrides only :meth:`torque` gets it called row by row here (one that
        overrides both and calls this through ``super()`` gets the library's law).
        """
        if self.torque_row_by_row:
            return np.array([self.torque(*row) for row in zip(q, e, xi, qd_dot, qd_ddot)])
        return feedforward_many(self.robot, q, qd_dot, qd_ddot,
                                coulomb=self.compensate_coulomb) + self._feedback_of(e, xi)

    @property
    def torque_row_by_row(self) -> bool:
        """Whether the class overrides :meth:`torque` alone: its :meth:`torque_many` is then
        :meth:`torque` called row by row, and its torques come from ``torque``."""
        cls = type(self)
        return cls.torque is not TrackingController.torque and (
            cls.torque_many is TrackingController.torque_many)

    def _feedback_of(self, e: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """:meth:`feedback`; a subclass's own must return one torque per entry of ``e`` (a
        scalar or another shape would be broadcast into the torque, or fail there as numpy's
        broadcast error): else an error naming the class and what it returned."""
        fb = self.feedback(e, xi)
        if type(self).feedback is TrackingController.feedback:
            return fb
        return law_result(fb, self, "feedback", np.shape(e), " like e")

    @property
    def certifiable(self) -> bool:
        """Whether Eq. (15) bounds this law: Eq. (14) itself, or a class overriding the law
        that says so (:attr:`bounded_by_eq15`)."""
        return not self.overrides_law or bool(type(self).bounded_by_eq15)

    @property
    def feedback_bound(self) -> np.ndarray:
        """(k_pi + k_di) p [N.m], shape (n,): the feedback's share of Eq. (15) (inf when
        unsaturated)."""
        return (self.gains.kp + self.gains.kd) * self.saturation.p

    def describe(self) -> dict[str, object]:
        out: dict[str, object] = {
            "name": self.name,
            "saturation": self.saturation.name,
            "p": float(self.saturation.p),
            "gains": self.gains.to_dict(),
        }
        if self.compensate_coulomb:  # the feedforward adds F_c tanh(q̇d / v_s)
            out["compensate_coulomb"] = True
        if self.overrides_law:  # a user's own law: the run says which class computed it
            out["class"] = f"{type(self).__module__}.{type(self).__qualname__}"
        return out


def law_result(value: object, controller: TrackingController, method: str,
               shape: tuple[int, ...], like: str = "") -> np.ndarray:
    """What a user's law returned, as a float array of ``shape``; else an InputError naming the
    law's class and ``method``, what it returned (None, a scalar, another shape or type) and
    what it must return (one torque per joint, ``like`` said after the shape)."""
    try:
        out = None if value is None else np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        out = None
    if out is None or out.shape != shape:
        got = ("None (no return statement?)" if value is None else
               f"a {type(value).__name__}" if out is None else
               "a scalar" if out.ndim == 0 else f"an array of shape {out.shape}")
        units = units_text(controller.robot.effort_units)
        raise InputError(f"the law {type(controller).__qualname__}.{method} returned {got}; it "
                         f"must return one torque per joint [{units}], an array of shape "
                         f"{shape}{like}")
    return out


def make_controller(name: str, robot: Robot, gains: Gains, *,
                    compensate_coulomb: bool = False) -> TrackingController:
    """The named controller ``name`` (see :data:`CONTROLLERS`) with ``gains``: an instance of
    Eq. (14), or of its spec's ``controller_class`` (a baseline such as ``computed_torque``).
    ``compensate_coulomb`` adds the believed dry friction to the feedforward
    (:class:`TrackingController`).

    Controllers that fix K_e = K_xi = I reject other error gains rather than ignore them.
    """
    spec = get_controller_spec(name)
    if spec.fixed_error_gain:
        for key in ("ke", "kxi"):
            arr = getattr(gains, key)
            if not np.all(arr == 1.0):
                j = robot.joint_names[int(np.argmax(arr != 1.0))]
                raise GainError(
                    key,
                    f"{name} ({spec.equation}) fixes {GAIN_UNITS[key][0]} = 1; leave it out "
                    "or use liu_zhu / moreno_valenzuela",
                    j,
                )
    return spec.cls(robot, gains, spec.saturation, name, compensate_coulomb=compensate_coulomb)
