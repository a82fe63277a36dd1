"""Every simulator applies the law users program against: ``controller.torque``.

Each case (every registered controller, the baselines ``computed_torque`` and
``saturated_pd_gravity`` among them, user subclasses overriding ``torque``, ``torque_many`` or
``feedback``, a user-registered saturation and a replaced built-in one) runs through every
simulator (continuous; sampled, compiled and numpy; batched with B = 1 and B > 1, compiled and
numpy), and the recorded torques must equal ``controller.torque`` evaluated at the recorded
states (q, e, xi and the trajectory's q̇d, q̈d at the recorded times).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.control import saturation as saturation_module
from boundtrack.sim import kernels
from boundtrack.sim.sampled import simulate_sampled

DURATION = 0.05  # [s]
Q0 = (0.3, -0.4)  # [rad]


class Zero(bt.TrackingController):
    """A law that applies no torque at all (overrides torque only)."""

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return np.zeros(self.robot.nv)


class Doubled(bt.TrackingController):
    """Twice the library's feedback (overrides feedback only)."""

    def feedback(self, e, xi):  # noqa: ANN001, ANN201
        return 2.0 * super().feedback(e, xi)


class Damped(bt.TrackingController):
    """Feedforward and a plain linear term (overrides torque and torque_many)."""

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return self.torque_many(q[None], e[None], xi[None], qd_dot[None], qd_ddot[None])[0]

    def torque_many(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        ff = bt.TrackingController.torque_many(self, q, e, xi, qd_dot, qd_ddot)
        return ff - self.feedback(e, xi) + 3.0 * e + 0.01 * xi


def _gains(robot: bt.Robot, fixed: bool) -> bt.Gains:
    if fixed:
        return bt.Gains.for_robot(robot, kp=[30.0, 8.0], kd=[5.0, 2.0], u=400.0)
    return bt.Gains.for_robot(robot, kp=[30.0, 8.0], kd=[5.0, 2.0], ke=[3.0, 2.0],
                              kxi=[2.0, 1.5], u=400.0)


def _named(name: str) -> Callable[[bt.Robot], bt.TrackingController]:
    spec = bt.CONTROLLERS[name]
    return lambda robot: bt.make_controller(name, robot, _gains(robot, spec.fixed_error_gain))


def _subclass(cls: type) -> Callable[[bt.Robot], bt.TrackingController]:
    return lambda robot: cls(robot, _gains(robot, False), "atan", cls.__name__)


def _user_saturation(robot: bt.Robot) -> bt.TrackingController:
    sat = bt.Saturation("half_atan", lambda x, s: 0.5 * np.arctan(s * x),
                        lambda x, s: 0.5 * s / (1.0 + (s * x) ** 2), np.pi / 4)
    return bt.TrackingController(robot, _gains(robot, False), sat, "half_atan")


CASES: dict[str, Callable[[bt.Robot], bt.TrackingController]] = {
    **{f"controller:{name}": _named(name) for name in bt.CONTROLLERS},
    "subclass:torque": _subclass(Zero),
    "subclass:feedback": _subclass(Doubled),
    "subclass:torque_many": _subclass(Damped),
    "saturation:user": _user_saturation,
}


@pytest.fixture
def replaced_atan() -> Iterator[bt.Saturation]:
    """``atan`` replaced in the registry by another function (restored afterwards)."""
    original = bt.get_saturation("atan")
    mine = bt.Saturation("atan", lambda x, s: np.arctan(2.0 * s * x), original.derivative,
                         original.p)
    bt.register_saturation(mine, replace=True)
    yield mine
    saturation_module.register_saturation(original, replace=True)


def _expected(ctrl: bt.TrackingController, run: bt.Run) -> np.ndarray:
    """controller.torque at every recorded state of ``run`` [N.m]."""
    robot = ctrl.robot
    _, vd, ad = ctrl_traj().evaluate_many(run.t)
    return np.array([ctrl.torque(robot.configuration(run.q[k]), run.e[k], run.xi[k], vd[k],
                                 ad[k]) for k in range(run.t.size)])


def ctrl_traj() -> bt.Trajectory:
    return bt.paper_trajectory()


def _check(ctrl: bt.TrackingController, run: bt.Run, compiled: bool) -> None:
    expected = _expected(ctrl, run)
    # math.atan / math.tanh may round differently from numpy's in the last bit
    tol = 1e-12 if compiled else 0.0
    np.testing.assert_allclose(run.tau, expected, rtol=tol, atol=tol)


def _simulators(ctrl: bt.TrackingController) -> dict[str, Callable[[], list[bt.Run]]]:
    tr = ctrl_traj()
    other = ctrl.gains.scaled(kp=0.5, kd=2.0)
    return {
        "continuous": lambda: [bt.simulate(ctrl, tr, DURATION, q0=Q0)],
        "sampled": lambda: [simulate_sampled(ctrl, tr, DURATION, q0=Q0)],
        "batch1": lambda: [bt.simulate_batch(ctrl, tr, DURATION, [bt.BatchMember(q0=Q0)]).run(0)],
        "batch3": lambda: [bt.simulate_batch(ctrl, tr, DURATION, [
            bt.BatchMember(q0=Q0), bt.BatchMember(q0=(0.1, 0.2), gains=other),
            bt.BatchMember(q0=(-0.5, 0.0))]).run(i) for i in range(3)],
    }


def _member_controllers(ctrl: bt.TrackingController, sim: str) -> list[bt.TrackingController]:
    if sim != "batch3":
        return [ctrl]
    return [ctrl, ctrl.replaced(gains=ctrl.gains.scaled(kp=0.5, kd=2.0)), ctrl]


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("sim", ["continuous", "sampled", "batch1", "batch3"])
@pytest.mark.parametrize("case", list(CASES))
def test_recorded_torque_is_the_controllers_torque(arm2, monkeypatch, case, sim,
                                                   compiled) -> None:
    if compiled:
        pytest.importorskip("numba")
    else:
        monkeypatch.setenv("BOUNDTRACK_NUMBA", "0")
    ctrl = CASES[case](arm2)
    runs = _simulators(ctrl)[sim]()
    for c, run in zip(_member_controllers(ctrl, sim), runs):
        _check(c, run, compiled)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("sim", ["continuous", "sampled", "batch1", "batch3"])
def test_a_replaced_saturation_is_honoured(arm2, monkeypatch, replaced_atan, sim,
                                           compiled) -> None:
    if not compiled:
        monkeypatch.setenv("BOUNDTRACK_NUMBA", "0")
    ctrl = bt.make_controller("liu_zhu", arm2, _gains(arm2, False))
    assert ctrl.saturation is replaced_atan
    assert kernels.saturation_code(ctrl.saturation) is None  # never the built-in kernel
    for c, run in zip(_member_controllers(ctrl, sim), _simulators(ctrl)[sim]()):
        _check(c, run, False)


@pytest.mark.parametrize("sim", ["continuous", "sampled", "batch1", "batch3"])
def test_a_law_that_applies_nothing_applies_nothing(arm2, sim) -> None:
    """The first reproduction: a subclass whose torque() is zero gives max |tau| = 0."""
    ctrl = _subclass(Zero)(arm2)
    for run in _simulators(ctrl)[sim]():
        assert np.max(np.abs(run.tau)) == 0.0


def test_the_sampled_tick_uses_the_replaced_atan(arm2, replaced_atan) -> None:
    """The second reproduction: the tick and controller.torque agree after a replacement."""
    ctrl = bt.make_controller("liu_zhu", arm2, _gains(arm2, False))
    sc = bt.SampledController(ctrl, ctrl_traj(), horizon=0.01)
    q = np.array([0.3, -0.4])
    tau = sc.compute(0.0, q)
    qd, vd, ad = ctrl_traj().evaluate(0.0)
    np.testing.assert_array_equal(tau, ctrl.torque(q, sc.e, sc.xi, vd, ad))


def test_each_simulator_reports_the_dispatch_it_chose(arm2, monkeypatch) -> None:
    pytest.importorskip("numba")
    tr = ctrl_traj()
    plain = _named("liu_zhu")(arm2)
    assert bt.simulate_batch(plain, tr, DURATION, 2).metadata["batch"]["law"] == "numpy (compiled)"
    user = _user_saturation(arm2)
    assert bt.simulate_batch(user, tr, DURATION, 2).metadata["batch"]["law"] == "numpy"
    mine = _subclass(Doubled)(arm2)
    assert bt.simulate_batch(mine, tr, DURATION, 2).metadata["batch"]["law"] == "custom"
    assert bt.simulate(mine, tr, DURATION).metadata["controller"]["class"].endswith("Doubled")


def test_the_baselines_are_among_the_cases() -> None:
    """The registered baselines run through every simulator above like the paper's laws."""
    assert {"controller:computed_torque", "controller:saturated_pd_gravity"} <= set(CASES)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_members_of_different_saturations_batch_together(arm2, monkeypatch, compiled) -> None:
    """Each member with its own controller (atan, linear, tanh, a user's saturation): every
    member's recorded torque is its own controller's, and its run equals its run alone."""
    if compiled:
        pytest.importorskip("numba")
    else:
        monkeypatch.setenv("BOUNDTRACK_NUMBA", "0")
    tr = ctrl_traj()
    ctrls = [_named(n)(arm2) for n in ("liu_zhu", "loria_ortega", "loria_nijmeijer")]
    ctrls.append(_user_saturation(arm2))
    batch = bt.simulate_batch(ctrls[0], tr, DURATION,
                              [bt.BatchMember(controller=c, q0=Q0) for c in ctrls])
    for i, c in enumerate(ctrls):
        run = batch.run(i)
        _check(c, run, compiled)
        alone = simulate_sampled(c, tr, DURATION, q0=Q0)
        if compiled:  # the user's saturation sends the batch down the numpy path
            np.testing.assert_allclose(run.q, alone.q, rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(run.q, alone.q)


class ThreeTorques(bt.TrackingController):
    """A law returning one torque too many (overrides torque only)."""

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return np.zeros(self.robot.nv + 1)


class OneNumber(bt.TrackingController):
    """A law returning a scalar instead of one torque per joint."""

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return 0.0


class Forgets(bt.TrackingController):
    """A law without a return statement."""

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        np.zeros(self.robot.nv)


class WideRows(bt.TrackingController):
    """A batched law returning rows of the wrong width (overrides torque_many only)."""

    def torque_many(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return np.zeros((len(q), self.robot.nv + 1))


class NaNRows(bt.TrackingController):
    """A batched law whose rows are NaN (overrides torque_many only)."""

    def torque_many(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return np.full(np.shape(e), np.nan)


class NotANumber(bt.TrackingController):
    """A law whose second joint's torque is NaN."""

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return np.array([0.0, np.nan])


class Infinite(bt.TrackingController):
    """A feedback that is infinite on the first joint."""

    def feedback(self, e, xi):  # noqa: ANN001, ANN201
        return np.array([np.inf, 0.0]) * np.ones_like(e)


class WideFeedback(bt.TrackingController):
    """A feedback of three torques on a 2-joint arm (numpy could not add it to the torque)."""

    def feedback(self, e, xi):  # noqa: ANN001, ANN201
        return np.zeros(3)


class ScalarFeedback(bt.TrackingController):
    """A feedback that is one number (numpy would spread it over every joint)."""

    def feedback(self, e, xi):  # noqa: ANN001, ANN201
        return 1.0


BAD_LAWS = {  # class -> (error, the method named, words of what is wrong)
    ThreeTorques: (bt.InputError, "torque", "an array of shape (3,)"),
    OneNumber: (bt.InputError, "torque", "a scalar"),
    Forgets: (bt.InputError, "torque", "None"),
    WideRows: (bt.InputError, "torque_many", ", 3); it must return one torque per joint"),
    NaNRows: (bt.SimulationError, "torque_many", "nan on joint 'joint1'"),
    NotANumber: (bt.SimulationError, "torque", "nan on joint 'joint2'"),
    Infinite: (bt.SimulationError, "torque", "inf on joint 'joint1'"),
    WideFeedback: (bt.InputError, "feedback", "an array of shape (3,)"),
    ScalarFeedback: (bt.InputError, "feedback", "a scalar"),
}


@pytest.mark.parametrize("sim", ["continuous", "sampled", "batch1", "batch3"])
@pytest.mark.parametrize("cls", list(BAD_LAWS), ids=lambda c: c.__name__)
def test_a_bad_law_is_named_with_what_is_wrong(arm2, cls, sim) -> None:
    """A user's law of the wrong shape, None, NaN or inf: every simulator stops at its first
    call with the law's class, its method and what it returned."""
    error, method, what = BAD_LAWS[cls]
    # continuous time records its samples with torque_many, which must hold to the same rules
    if method == "torque_many" and sim not in ("batch3", "continuous"):
        pytest.skip("one member is computed by torque, which this class leaves alone")
    if sim == "batch3" and cls is Infinite:
        method = "torque_many"  # the library's torque_many around the overridden feedback
    run = _simulators(_subclass(cls)(arm2))[sim]
    with pytest.raises(error) as info:
        run()
    message = str(info.value)
    assert f"the law {cls.__name__}.{method} returned" in message, message
    assert what in message, message
    stopped = getattr(info.value, "run", None)  # a run stopped at its first sample, if any
    assert stopped is None or stopped.success is False and "samples" in repr(stopped)


def test_a_bad_law_is_refused_by_the_real_loop_too(arm2) -> None:
    """The controller a robot's loop calls checks the law before a torque leaves it."""
    loop = bt.SampledController(NotANumber(arm2, _gains(arm2, False)), ctrl_traj(), 1000.0)
    loop.reset()
    with pytest.raises(bt.SimulationError, match="NotANumber.torque returned a non-finite"):
        loop.compute(0.0, np.zeros(2))


class Halved(bt.TrackingController):
    """Half the library's feedback, declared to obey Eq. (15) with its own feedback share."""

    bounded_by_eq15 = True

    def feedback(self, e, xi):  # noqa: ANN001, ANN201
        return 0.5 * super().feedback(e, xi)

    @property
    def feedback_bound(self) -> np.ndarray:
        return 0.5 * super().feedback_bound


@pytest.mark.parametrize("cls", [Zero, Doubled, Damped, NotANumber], ids=lambda c: c.__name__)
def test_certify_refuses_a_law_it_cannot_bound(arm2, cls) -> None:
    """certify and design_gains bound Eq. (14): a law of one's own is refused, naming its
    class, the methods it overrides and how to declare a bound, rather than certified as if
    it were Eq. (14)."""
    ctrl = _subclass(cls)(arm2)
    own = [m for m in ("torque", "torque_many", "feedback") if m in vars(cls)]
    for call in (bt.certify, bt.design_gains):
        with pytest.raises(bt.InputError) as info:
            call(ctrl, ctrl_traj(), 1.0)
        message = str(info.value)
        assert f"{cls.__name__} overrides {', '.join(own)}" in message, message
        assert f"{cls.__name__}.bounded_by_eq15 = True" in message, message


def test_certify_takes_a_declared_law_with_its_feedback_bound(arm2) -> None:
    """A class that declares Eq. (15) is certified with its own feedback share."""
    gains = _gains(arm2, False)
    mine = bt.certify(Halved(arm2, gains, "atan"), ctrl_traj(), 1.0)
    eq14 = bt.certify(bt.TrackingController(arm2, gains, "atan"), ctrl_traj(), 1.0)
    for a, b, share in zip(mine.joints, eq14.joints, Halved(arm2, gains).feedback_bound):
        assert a.feedforward == b.feedforward and a.feedback_term == share
        assert a.bound == b.feedforward + share


def test_the_baselines_declare_their_bounds(arm2) -> None:
    """computed_torque is certified never (its feedback is unbounded), saturated_pd_gravity by
    the analytic Eq. (15) bound, which adds |G_i| among its terms."""
    tr = ctrl_traj()
    ct = bt.certify(_named("computed_torque")(arm2), tr, 1.0)
    assert not ct.certified and all(np.isinf(j.bound) for j in ct.joints)
    pd = bt.certify(_named("saturated_pd_gravity")(arm2), tr, 1.0)
    assert all(j.gravity_term <= j.feedforward for j in pd.joints)


#: q_1 [rad] above which the laws below fail; the runs from Q0 cross it near t = 0.7 s.
FAIL_ABOVE = 0.5


class NaNAbove(bt.TrackingController):
    """The library's law, NaN once q_1 passes FAIL_ABOVE (a user's law gone wrong mid-run)."""

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        tau = super().torque(q, e, xi, qd_dot, qd_ddot)
        return tau * np.nan if q[0] > FAIL_ABOVE else tau


class RaisesAbove(bt.TrackingController):
    """The library's law, raising once q_1 passes FAIL_ABOVE."""

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        if q[0] > FAIL_ABOVE:
            raise ZeroDivisionError("the user's own bug")
        return super().torque(q, e, xi, qd_dot, qd_ddot)


@pytest.mark.parametrize("sim", ["continuous", "stepped", "sampled"])
@pytest.mark.parametrize("cls", [NaNAbove, RaisesAbove], ids=lambda c: c.__name__)
def test_a_law_failing_mid_run_ends_the_run_there(arm2, cls, sim, monkeypatch, tmp_path) -> None:
    """A user's law that returns NaN or raises mid-run: SimulationError naming the law and the
    time, with the run up to there (saved and loaded), as for a diverging run. Below
    FAIL_ABOVE the law is the library's, so the time is where the library's run crosses it."""
    from boundtrack.sim import continuous

    gains, tr = _gains(arm2, False), ctrl_traj()
    simulate = simulate_sampled if sim == "sampled" else bt.simulate
    if sim == "stepped":  # the step-by-step driver alone (the whole-run try skipped)
        monkeypatch.setattr(continuous, "_integrate_whole", lambda *args: None)
    ref = simulate(bt.TrackingController(arm2, gains, "atan"), tr, 1.0, q0=Q0)
    crossing = float(ref.t[np.argmax(ref.q[:, 0] > FAIL_ABOVE)])
    assert 0.5 < crossing < 0.9
    with pytest.raises(bt.SimulationError) as info:
        simulate(cls(arm2, gains, "atan"), tr, 1.0, q0=Q0)
    exc, message = info.value, str(info.value)
    assert f"the law {cls.__name__}.torque " in message and f"t = {exc.time:.6g} s" in message
    if cls is RaisesAbove:
        assert "raised ZeroDivisionError: the user's own bug" in message
        assert isinstance(exc.__cause__, ZeroDivisionError)  # the user's traceback is kept
    if sim == "sampled":  # the first tick past the threshold
        assert exc.time == crossing
    else:  # in the integrator step that crosses it (steps are a few ms here)
        assert crossing - 0.01 < exc.time <= crossing
    run = exc.run
    assert run.success is False and run.message == message
    assert run.t[-1] <= exc.time and np.all(run.q[:, 0] <= FAIL_ABOVE)
    # the same run up to there, within the integrator's tolerances (the law's own numpy path
    # and the library's arithmetic round differently in the last bits)
    np.testing.assert_allclose(run.q, ref.q[: run.t.size], rtol=0, atol=1e-6)  # [rad]
    back = bt.load_run(run.save(tmp_path / "stopped.npz"))
    assert back.success is False and back.message == message


@pytest.mark.parametrize("size", [1, 3])
@pytest.mark.parametrize("cls", [NaNAbove, RaisesAbove], ids=lambda c: c.__name__)
def test_a_law_failing_mid_batch_stops_its_members_there(arm2, cls, size) -> None:
    """In a batch, a user's law failing mid-run stops every running member at that tick, with
    the law, the time and the samples up to there, as a member that diverges stops (the law
    is called for the whole batch, so no member goes on). Below FAIL_ABOVE the law is the
    library's, so the time is the first tick where the library's run passes it."""
    gains, tr = _gains(arm2, False), ctrl_traj()
    ref = simulate_sampled(bt.TrackingController(arm2, gains, "atan"), tr, 1.0, q0=Q0)
    k = int(np.argmax(ref.q[:, 0] > FAIL_ABOVE))
    assert 0.5 < ref.t[k] < 0.9
    batch = bt.simulate_batch(cls(arm2, gains, "atan"), tr, 1.0,
                              [bt.BatchMember(q0=Q0)] * size)
    assert not batch.success.any() and np.all(batch.samples == k)
    for i in range(size):
        message = batch.messages[i]
        assert f"the law {cls.__name__}.torque " in message, message
        assert f"at t = {ref.t[k]:.6g} s" in message, message
        member = batch.run(i)
        assert member.success is False and member.t[-1] == ref.t[k - 1]
        np.testing.assert_allclose(member.q, ref.q[:k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.q_final[i], ref.q[k], rtol=0, atol=1e-12)
