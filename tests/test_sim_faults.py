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


# ----------------------------------------------------------------------------------------------
# a user's measurement of q, and a user's metadata


def _after(calls: int, bad):  # noqa: ANN001, ANN202
    """A measurement that reads q exactly ``calls`` times, then returns ``bad(q)``."""
    seen = {"n": 0}

    def sensor(q):  # noqa: ANN001, ANN202
        seen["n"] += 1
        return q if seen["n"] <= calls else bad(q)

    return sensor


@pytest.mark.parametrize("bad, error, words", [
    (lambda q: q[:1], bt.InputError, "returned an array of shape (1,); it must return the "
                                     "measured joint positions [rad or m], an array of shape (2,)"),
    (lambda q: None, bt.InputError, "returned None (no return statement?)"),
    (lambda q: q * np.nan, bt.SimulationError, "returned a non-finite reading, nan on joint "
                                               "'joint1'"),
    (lambda q: 1 / 0, bt.SimulationError, "raised ZeroDivisionError: division by zero"),
], ids=["shape", "none", "nan", "raises"])
def test_a_bad_measurement_is_named_and_a_run_keeps_what_came_before(arm2, bad, error, words):
    """A ``measure`` that returns another shape, None or a NaN, or raises: an error naming the
    function and what is wrong (before: Pinocchio's C++ argument error, or, in a batch, numpy
    broadcasting one reading to both joints without a word). A NaN or an exception 10 ticks in
    ends the run there, its 10 good samples kept."""
    ctrl = bt.make_controller("liu_zhu", arm2, _gains(arm2))
    traj = bt.paper_trajectory()
    with pytest.raises(error) as info:
        bt.simulate_sampled(ctrl, traj, 0.05, measure=_after(10, bad))
    assert str(info.value).startswith("the measurement sensor ") and words in str(info.value)
    if error is bt.SimulationError:
        assert info.value.run.t.size == 10 and info.value.time == pytest.approx(0.01)
    batch = [bt.BatchMember(), bt.BatchMember(), bt.BatchMember(measure=_after(10, bad))]
    if error is bt.InputError:
        with pytest.raises(error, match=r"^batch member 2: the measurement sensor returned"):
            bt.simulate_batch(ctrl, traj, 0.05, batch)
    else:  # the law runs for every member at once: all stop at that tick, and say why
        out = bt.simulate_batch(ctrl, traj, 0.05, batch)
        assert not out.success.any() and out.samples.tolist() == [10, 10, 10]
        assert all(m.startswith("batch member 2: the measurement sensor") for m in out.messages)


def test_metadata_is_checked_before_the_run(arm2, tmp_path):
    """``metadata=`` is kept in the run file as JSON: a value JSON does not take, a key that is
    not text, or one of the keys the simulator writes itself (a wrong ``joint_names`` would
    make every reader misread the run) is refused before the run, naming the key; numpy arrays
    and scalars are kept as lists and numbers."""
    ctrl = bt.make_controller("liu_zhu", arm2, _gains(arm2))
    traj = bt.paper_trajectory()
    for simulate in (bt.simulate, bt.simulate_sampled,
                     lambda *a, **k: bt.simulate_batch(*a[:3], 1, **k)):
        with pytest.raises(bt.InputError, match=r"metadata\['x'\] cannot be kept with the run"):
            simulate(ctrl, traj, 0.01, metadata={"x": object()})
        with pytest.raises(bt.InputError, match=r"metadata key 'joint_names' is one the run "
                                                r"records itself; put yours under another"):
            simulate(ctrl, traj, 0.01, metadata={"joint_names": ["a", "b", "c"]})
        with pytest.raises(bt.InputError, match=r"metadata key 1 is not text \(int\)"):
            simulate(ctrl, traj, 0.01, metadata={1: "one"})
    run = bt.simulate_sampled(ctrl, traj, 0.01, metadata={"gains_grid": np.arange(3),
                                                          "scale": np.float64(2.5)})
    back = bt.load_run(run.save(tmp_path / "run.npz")).metadata
    assert back["gains_grid"] == [0, 1, 2] and back["scale"] == 2.5
    assert back["joint_names"] == ["joint1", "joint2"]


def test_every_key_a_simulator_writes_is_reserved(arm2):
    """The reserved keys are those the simulators write (an identity: a key added to a run's
    metadata without being reserved could be replaced by a user's)."""
    from boundtrack.sim.run import RESERVED_METADATA

    ctrl = bt.make_controller("liu_zhu", arm2, _gains(arm2))
    traj = bt.paper_trajectory()
    locked = bt.load_robot("ur5", locked_joints={"wrist_3_joint": 0.0})
    ur5 = bt.make_controller("liu_zhu", locked, bt.Gains.for_robot(locked, kp=1.0, kd=1.0))
    written = set()
    for run in (bt.simulate(ctrl, traj, 0.01), bt.simulate_sampled(ctrl, traj, 0.01, plant=arm2),
                bt.simulate_batch(ctrl, traj, 0.01, 2).run(1),
                bt.simulate_sampled(ur5, bt.Sinusoid(np.zeros(5), np.full(5, 0.1), np.ones(5)),
                                    0.01)):
        written |= set(run.metadata)
    assert written == RESERVED_METADATA
