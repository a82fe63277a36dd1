"""Controllers users would pick instead of a bounded law, registered in :data:`CONTROLLERS`.

Each reads joint positions only, like every controller here: the velocity error is the filter
output xi of Eqs. (11)-(13). Each is a :class:`~boundtrack.control.law.TrackingController`
subclass overriding ``torque`` and ``torque_many``, so every simulator runs it as it runs a
user's own law, and ``clip = true`` (saturating the applied torque at tau_M) is what an actuator
does to it: a drive's current limit, or MuJoCo's ``ctrlrange``.

``computed_torque`` (:class:`ComputedTorque`), unbounded::

    tau = M(q) (q̈d + K_d xi + K_p e) + C(q, q̇d) q̇d + G(q) + F_v q̇d

one RNEA at (q, q̇d, q̈d + K_d xi + K_p e) plus F_v q̇d. The feedback is an acceleration, so
K_p is in [1/s^2] and K_d in [1/s] (:attr:`ControllerSpec.gain_units`); with the exact model
and xi = ė the error obeys ë + K_d ė + K_p e = 0 on every joint, whatever M(q).

PD+ (Paden & Panja 1988) is tau = M(q) q̈d + C(q, q̇) q̇d + G(q) + K_p e + K_d ė. With positions
only, ė is replaced by xi and the unmeasured q̇ in C(q, q̇) q̇d by q̇d, which is Eq. (39):
``loria_ortega`` is the PD+ baseline (run it with ``clip = true``), and no second name is
registered for the same law.

``saturated_pd_gravity`` (:class:`SaturatedPDGravity`), bounded by design::

    tau = G(q) + K_p Sat(e, K_e) + K_d Sat(xi, K_xi)       (Sat = atan)

|tau_i| <= max_q |G_i(q)| + (k_pi + k_di) p whatever e and xi, but without the feedforward of
the motion (M q̈d + C q̇d + F_v q̇d) it does not track a moving q_d exactly: the error settles
where the feedback supplies that feedforward.
"""

from __future__ import annotations

import numpy as np

from ..model.dynamics import feedforward, feedforward_many, gravity
from .law import CONTROLLERS, ControllerSpec, TrackingController


class ComputedTorque(TrackingController):
    """Computed torque on the filter's xi: M(q) (q̈d + K_d xi + K_p e) + C(q, q̇d) q̇d + G(q)
    + F_v q̇d [N.m], with K_p [1/s^2] and K_d [1/s]; unbounded (module docstring)."""

    #: Eq. (15) with an infinite feedback share: ``certify`` reports it as never certified.
    bounded_by_eq15 = True

    def acceleration(self, e: np.ndarray, xi: np.ndarray, qd_ddot: np.ndarray) -> np.ndarray:
        """The commanded acceleration q̈d + K_d xi + K_p e [rad/s^2], on (n,) or (B, n) rows."""
        return qd_ddot + self.gains.kd * xi + self.gains.kp * e

    def torque(
        self, q: np.ndarray, e: np.ndarray, xi: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray
    ) -> np.ndarray:
        """One RNEA at (q, q̇d, q̈d + K_d xi + K_p e) plus F_v q̇d [N.m]."""
        return feedforward(self.robot, q, qd_dot, self.acceleration(e, xi, qd_ddot),
                           coulomb=self.compensate_coulomb)

    def torque_many(
        self, q: np.ndarray, e: np.ndarray, xi: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray
    ) -> np.ndarray:
        """:meth:`torque` for each row (one batched RNEA call) [N.m]."""
        return feedforward_many(self.robot, q, qd_dot, self.acceleration(e, xi, qd_ddot),
                                coulomb=self.compensate_coulomb)

    @property
    def feedback_bound(self) -> np.ndarray:
        """inf per joint: M(q) multiplies the feedback, which no saturation bounds."""
        return np.full(self.robot.nv, np.inf)


class SaturatedPDGravity(TrackingController):
    """G(q) + K_p Sat(e, K_e) + K_d Sat(xi, K_xi) [N.m]: bounded, no motion feedforward."""

    #: Its feedforward G(q) is bounded by the gravity bound of Eq. (15) (``certify`` uses that
    #: term alone for it, with either method).
    bounded_by_eq15 = True
    gravity_feedforward = True

    def torque(
        self, q: np.ndarray, e: np.ndarray, xi: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray
    ) -> np.ndarray:
        """G(q) plus the saturated feedback [N.m] (q̇d and q̈d are not used)."""
        return gravity(self.robot, q) + self.feedback(e, xi)

    def torque_many(
        self, q: np.ndarray, e: np.ndarray, xi: np.ndarray, qd_dot: np.ndarray, qd_ddot: np.ndarray
    ) -> np.ndarray:
        """:meth:`torque` for each row [N.m]."""
        g = np.array([gravity(self.robot, row) for row in q]).reshape(len(q), self.robot.nv)
        return g + self.feedback(e, xi)


#: The baselines' specs, registered in :data:`~boundtrack.control.law.CONTROLLERS`.
BASELINES = (
    ControllerSpec(
        "computed_torque", "linear", True, "computed torque",
        "M(q)(q̈d + K_d xi + K_p e) + C q̇d + G + F_v q̇d, unbounded; K_p [1/s^2], K_d [1/s]",
        controller_class=ComputedTorque, gain_units=(("kp", "1/s^2"), ("kd", "1/s")),
    ),
    ControllerSpec(
        "saturated_pd_gravity", "atan", False, "saturated PD + gravity",
        "G(q) + K_p Sat(e, K_e) + K_d Sat(xi, K_xi): bounded, does not track exactly",
        controller_class=SaturatedPDGravity,
    ),
)

for _spec in BASELINES:  # replace: a reload of this module re-registers its own classes
    CONTROLLERS.register(_spec.name, _spec, replace=True)
