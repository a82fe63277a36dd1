"""Shared fixtures: robots and the paper's setting."""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt


@pytest.fixture(scope="session")
def arm2() -> bt.Robot:
    """The paper's 2-DOF direct-drive arm (models/direct_drive_2dof.urdf)."""
    return bt.load_robot("direct_drive_2dof")


@pytest.fixture(scope="session")
def paper_gains(arm2: bt.Robot) -> bt.Gains:
    """K_p, K_d, K_e = K_xi, U of the paper's liu_zhu run."""
    return bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2], u=500)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
