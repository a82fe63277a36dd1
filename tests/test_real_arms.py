"""Arms as their URDFs describe them: mimic joints, prismatic units, certificates within the joint
limits, names that resolve to the right files, effort limits for arms without one.

The URDFs in tests/data are small hand-written arms whose numbers are checked by hand here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.model.load import robot_from_model

DATA = Path(__file__).parent / "data"
G = 9.81  # [m/s^2], Pinocchio's default gravity


# ----------------------------------------------------------------------------------------------
# mimic joints


def _mimic_arm_gravity(q1: float, q2: float, s1: float, s2: float) -> np.ndarray:
    """G(q) [N.m] of tests/data/mimic_gripper_arm.urdf by hand, from the potential energy.

    In the x-z plane a body at distance d along a link at angle a (about y) is at height
    -d sin a. Heights: upper COM -0.5 sin a (2 kg); fore COM -sin a - 0.25 sin b (1 kg);
    finger1 -sin a - 0.5 sin b + s1 cos b; finger2 -sin a - (0.5 + s2) sin b (0.1 kg each), with
    a = q1, b = q1 + q2. G = dV/dq, V = g sum m z.
    """
    a, b = q1, q1 + q2
    ca, cb, sb = np.cos(a), np.cos(b), np.sin(b)
    g2 = -(1.0 * 0.25 * cb + 0.1 * (0.5 * cb + s1 * sb) + 0.1 * (0.5 + s2) * cb)
    g1 = -(2.0 * 0.5 * ca + (1.0 + 0.1 + 0.1) * ca) + g2
    return G * np.array([g1, g2])


def test_mimic_follower_is_held_with_its_leader_never_actuated() -> None:
    path = DATA / "mimic_gripper_arm.urdf"
    r = bt.load_urdf(path)
    # the follower finger2 is not a joint of the robot; the group is held (finger1 at 0 clipped
    # into [0, 0.04] m, finger2 at 1.5 x 0 + 0.01 m)
    assert r.nv == 2 and r.joint_names == ["shoulder", "elbow"]
    assert r.locked_joints == {"finger1": 0.0, "finger2": pytest.approx(0.01)}
    assert r.mimic == {"finger2": ("finger1", 1.5, 0.01)}
    assert "finger2 = 0.01 m (mimics finger1" in r.describe()

    # held where the leader is put: finger2 = 1.5 x 0.02 + 0.01 = 0.04 m
    r = bt.load_urdf(path, locked_joints={"finger1": 0.02})
    assert r.locked_joints["finger2"] == pytest.approx(0.04)
    for q in ([0.3, -0.5], [-1.2, 2.0], [0.0, 0.0]):
        got = pin.computeGeneralizedGravity(r.model, r.data, np.array(q))
        np.testing.assert_allclose(got, _mimic_arm_gravity(*q, s1=0.02, s2=0.04), atol=1e-12)
    # hand value at (0.3, -0.5): -2.448286 x 9.81 on the shoulder
    got = pin.computeGeneralizedGravity(r.model, r.data, np.array([0.3, -0.5]))
    assert got[0] == pytest.approx(-24.01769, abs=1e-4)

    # a follower value that contradicts its leader names both and the fix
    with pytest.raises(bt.ModelError, match="'finger2' mimics 'finger1'.*leave 'finger2' out"):
        bt.load_urdf(path, locked_joints={"finger1": 0.02, "finger2": 0.01})
    # a Pinocchio mimic model (followers outside nv) is refused, not half-supported
    with pytest.raises(bt.ModelError, match="'finger2' is a Pinocchio mimic joint"):
        robot_from_model(pin.buildModelFromUrdf(str(path), mimic=True), name="m", source="m")
