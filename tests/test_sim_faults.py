"""The simulators on inputs and laws at the edge: each ends with a specific message or a run.

A user's law that fails at a state keeps the run up to that state whichever of the simulator's
passes meets it first: the continuous integration (which calls ``torque``) or the recording of
the samples afterwards (which calls ``torque_many`` on all of them at once).
"""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt

DURATION = 0.5  # [s]


@pytest.fixture(scope="module")
def arm2() -> bt.Robot:
    return bt.load_robot("direct_drive_2dof")


def _gains(robot: bt.Robot) -> bt.Gains:
    return bt.Gains.for_robot(robot, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2], u=500)


class FailsWhenRecorded(bt.TrackingController):
    """The library's law for one state (what the integrator calls); its batched form, what the
    recorded samples are computed with, raises once q_1 passes ``above`` [rad]."""

    above = 0.0

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return super().torque(q, e, xi, qd_dot, qd_ddot)

    def torque_many(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        if np.any(q[:, 0] > self.above):
            raise ZeroDivisionError("the user's own bug")
        return super().torque_many(q, e, xi, qd_dot, qd_ddot)


def test_a_law_failing_only_on_the_recorded_samples_keeps_the_run_up_to_there(
        arm2, tmp_path) -> None:
    gains, tr = _gains(arm2), bt.paper_trajectory()
    ref = bt.simulate(bt.TrackingController(arm2, gains, "atan"), tr, DURATION)
    law = FailsWhenRecorded(arm2, gains, "atan")
    law.above = float(np.quantile(ref.q[:, 0], 0.5))
    k = int(np.argmax(ref.q[:, 0] > law.above))  # the first sample past it
    assert 0 < k < ref.t.size - 1
    with pytest.raises(bt.SimulationError) as info:
        bt.simulate(law, tr, DURATION)
    exc, message = info.value, str(info.value)
    assert message == ("the law FailsWhenRecorded.torque_many raised ZeroDivisionError: the "
                       f"user's own bug at t = {ref.t[k]:.6g} s")
    assert exc.time == ref.t[k] and isinstance(exc.__cause__, ZeroDivisionError)
    run = exc.run
    assert run.success is False and run.message == message and run.t.size == k
    np.testing.assert_array_equal(run.q, ref.q[:k])  # the same integration, cut there
    np.testing.assert_allclose(run.tau, ref.tau[:k], rtol=1e-12, atol=1e-12)
    back = bt.load_run(run.save(tmp_path / "stopped.npz"))
    assert back.success is False and back.message == message and back.t.size == k


def test_a_law_failing_on_the_first_recorded_sample_gives_no_run(arm2) -> None:
    law = FailsWhenRecorded(arm2, _gains(arm2), "atan")
    law.above = -np.inf
    with pytest.raises(bt.SimulationError, match=r"torque_many raised .* at t = 0 s") as info:
        bt.simulate(law, bt.paper_trajectory(), 0.05)
    assert info.value.run is None and info.value.time == 0.0


@pytest.mark.parametrize("bad", [float("nan"), 0.0, -1.0])
@pytest.mark.parametrize("sim", ["sampled", "batch", "continuous"])
def test_a_speed_limit_that_is_not_positive_is_refused(arm2, sim, bad) -> None:
    # a NaN max_velocity switched a sampled or batched run's divergence check off (every
    # comparison with NaN is false), and 0 stopped it at its first step as 'diverged'
    ctrl = bt.TrackingController(arm2, _gains(arm2), "atan")
    run = {"sampled": bt.simulate_sampled, "continuous": bt.simulate,
           "batch": lambda *a, **k: bt.simulate_batch(*a, members=2, **k)}[sim]
    with pytest.raises(bt.InputError, match=r"max_velocity \[rad/s\] must be a positive"):
        run(ctrl, bt.paper_trajectory(), 0.01, max_velocity=bad)
