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


# The torque guarantee under fire (tests/test_properties.py): states tried and violations found per
# robot and controller, printed at the end of the pytest output.
_TORQUE_TALLY = pytest.StashKey[dict]()


@pytest.fixture(scope="session")
def torque_tally(request: pytest.FixtureRequest) -> dict:
    """{(robot, controller, bound): [states tried, violations found]} for the final summary."""
    return request.config.stash.setdefault(_TORQUE_TALLY, {})


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:  # noqa: ARG001
    tally = config.stash.get(_TORQUE_TALLY, {})
    if not tally:
        return
    tr = terminalreporter
    tr.write_sep("=", "torque bound under fire: |tau_i| checked at random states, huge e and xi")
    head = f"{'robot':20s} {'controller':20s} {'bound':28s} {'states':>10s} {'violations':>11s}"
    tr.write_line(head)
    for (robot, controller, bound), (states, violations) in sorted(tally.items()):
        tr.write_line(f"{robot:20s} {controller:20s} {bound:28s} {states:>10,d} {violations:>11d}")
    total = sum(s for s, _ in tally.values())
    bad = sum(v for _, v in tally.values())
    tr.write_line(f"total: {total:,d} states tried, violations found: {bad}")
