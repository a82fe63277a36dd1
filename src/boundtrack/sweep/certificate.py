"""Eq. (16) per sweep member, from :mod:`boundtrack.analysis.certificate`.

The certified bound of joint i is B_i = F_i + (k_pi + k_di) p (Eq. (15) maximized over every
configuration and t in [0, T]): F_i, the feedforward part, depends only on the model the
controller believes and the trajectory, so
:func:`~boundtrack.analysis.certificate.feedforward_bound` runs once per believed model and each
member adds its gains' share. A member is certified when every B_i is finite and below tau_iM,
the rule of :func:`~boundtrack.analysis.certificate.certify` with no margin
(``tests/test_sweep.py`` checks the two agree).
"""

from __future__ import annotations

import numpy as np

from ..analysis.certificate import feedforward_bound
from ..control.law import TrackingController
from ..control.trajectories import Trajectory
from ..model.robot import Robot


def feedforward_part(robot: Robot, trajectory: Trajectory, duration: float) -> np.ndarray:
    """F_i [N.m]: the guaranteed bound of the feedforward of Eq. (14) on [0, duration]."""
    return feedforward_bound(robot, trajectory, duration)[0]


def member_bound(
    ff: np.ndarray, controller: TrackingController, effort_limit: np.ndarray
) -> tuple[bool, np.ndarray]:
    """(certified, B) with B_i = F_i + (k_pi + k_di) p [N.m] against tau_iM; a law Eq. (15)
    does not bound (a law of one's own that does not declare it, :attr:`~boundtrack.control.
    law.TrackingController.certifiable`) has B = inf: never certified."""
    if not controller.certifiable:
        return False, np.full(np.shape(ff), np.inf)
    bound = ff + controller.feedback_bound
    return bool(np.all(np.isfinite(bound)) and np.all(bound < effort_limit)), bound
