"""The optional compiled tick kernel agrees with the numpy path it replaces."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.sim import kernels
from boundtrack.sim.sampled import SampledController, simulate_sampled

CASES = [("liu_zhu", False), ("loria_nijmeijer", True), ("loria_ortega", False), ("msc", True)]


@pytest.fixture(autouse=True)
def _compiled_unless_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    """These tests choose the path themselves (numpy_path, BOUNDTRACK_NUMBA set inside them): a
    BOUNDTRACK_NUMBA=0 in the caller's environment would leave no compiled path to compare."""
    monkeypatch.delenv("BOUNDTRACK_NUMBA", raising=False)

def numpy_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("BOUNDTRACK_NUMBA", "0")
    assert not kernels.enabled()


def controller(robot: bt.Robot, name: str) -> bt.TrackingController:
    if name in ("liu_zhu", "moreno_valenzuela"):
        g = bt.Gains.for_robot(robot, kp=[30.0, 12.0], kd=[6.0, 3.0], ke=[3.0, 2.0],
                               kxi=[2.0, 1.5], u=[500.0, 300.0])
    else:
        g = bt.Gains.for_robot(robot, kp=[30.0, 12.0], kd=[6.0, 3.0], u=[500.0, 300.0])
    return bt.make_controller(name, robot, g)


@pytest.mark.parametrize("name,clip", CASES)
def test_kernel_source_equals_the_numpy_tick(arm2, monkeypatch, name, clip) -> None:
    """The kernel's Python source (what numba compiles) against SampledController's numpy path,
    tick by tick from random states: the same operations, so the same bits."""
    c = controller(arm2, name)
    tr = bt.paper_trajectory()
    numpy_path(monkeypatch)
    sc = SampledController(c, tr, rate=1000.0, clip=clip, horizon=0.05)
    n = arm2.nv
    tick = sc.tick
    table = tick.table
    code = kernels.saturation_code(c.saturation)
    p = kernels.parameters(c.gains.u, c.gains.ke, c.gains.kxi, c.gains.kp, c.gains.kd, tick.a,
                           tick.b, arm2.effort_limit, np.full(n, code))
    fl = kernels.flags(kernels.saturation_code(c.saturation), sc.law.friction, clip)
    rng = np.random.default_rng(11)
    w = np.zeros((3, n))
    for k in range(40):
        q = rng.normal(size=n) * (3.0 if k % 7 == 0 else 0.2)  # huge errors too
        tau = sc.compute(k / 1000.0, q).copy()
        if k == 0:
            w[0] = sc.r  # the first tick starts the filter (numpy path in both)
            continue
        mine = pin.rnea(arm2.model, arm2.data, q, table[1][k], table[2][k])
        kernels.tick_feedback(mine, q, table[0][k], table[1][k] * arm2.friction, w, p, fl)
        if c.saturation.name == "linear":
            np.testing.assert_array_equal(mine, tau)
        else:  # math.atan / math.tanh may round differently from numpy's in the last bit
            np.testing.assert_allclose(mine, tau, rtol=1e-14, atol=1e-14)
        np.testing.assert_array_equal(w, tick.w)  # e, xi and the filter update: bit for bit


@pytest.mark.parametrize("name,clip", CASES)
def test_compiled_runs_agree_with_the_numpy_runs(arm2, monkeypatch, name, clip) -> None:
    pytest.importorskip("numba")
    c = controller(arm2, name)
    tr = bt.paper_trajectory()
    fast = simulate_sampled(c, tr, 0.5, clip=clip, q0=[0.3, -0.4])
    numpy_path(monkeypatch)
    slow = simulate_sampled(c, tr, 0.5, clip=clip, q0=[0.3, -0.4])
    for key in ("q", "v", "e", "xi", "tau"):
        a, b = getattr(fast, key), getattr(slow, key)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=key)


def test_the_kernel_is_used_only_where_it_applies(arm2, monkeypatch) -> None:
    pytest.importorskip("numba")
    c = controller(arm2, "liu_zhu")
    sc = SampledController(c, bt.paper_trajectory(), horizon=0.01)
    assert sc.compute.__name__ == "compute_compiled"
    monkeypatch.setenv("BOUNDTRACK_NUMBA", "0")
    assert SampledController(c, bt.paper_trajectory()).compute.__name__ == "compute"
    monkeypatch.delenv("BOUNDTRACK_NUMBA")
    kinova = bt.load_robot("kinova")  # continuous joints: the numpy path
    g = bt.Gains.for_robot(kinova, kp=5.0, kd=1.0)
    tr = bt.RampedSinusoid(offset=kinova.default_posture(), ramp=0.0, amplitude=0.1, omega=1.0,
                           rate=1.0)
    assert SampledController(bt.make_controller("msc", kinova, g), tr).compute.__name__ == "compute"
    # the first tick after reset() starts the filter on the numpy path, later ones compile
    sc.reset()
    q = np.array([0.1, 0.2])
    taus = [sc.compute(k / 1000.0, q).copy() for k in range(3)]
    monkeypatch.setenv("BOUNDTRACK_NUMBA", "0")
    ref = SampledController(c, bt.paper_trajectory(), horizon=0.01)
    np.testing.assert_allclose(taus, [ref.compute(k / 1000.0, q) for k in range(3)], rtol=1e-13)


def test_user_saturations_are_not_mistaken_for_built_ins() -> None:
    atan = bt.get_saturation("atan")
    mine = bt.Saturation("atan", lambda x, s: np.arctan(s * x) * 0.5, atan.derivative, atan.p / 2)
    assert kernels.saturation_code(atan) == 0
    assert kernels.saturation_code(mine) is None
    assert kernels.flags(1, True, True) == 13


@pytest.mark.parametrize("name,clip", CASES)
def test_rhs_kernel_source_equals_the_numpy_right_hand_side(arm2, monkeypatch, name,
                                                              clip) -> None:
    from boundtrack.sim.continuous import ClosedLoop

    c = controller(arm2, name)
    tr = bt.paper_trajectory()
    numpy_path(monkeypatch)
    loop = ClosedLoop(c, tr, clip=clip)
    assert loop._kernel is None
    g = c.gains
    p = np.vstack([g.u, g.ke, g.kxi, g.kp, g.kd, arm2.friction, arm2.effort_limit])
    fl = kernels.flags(kernels.saturation_code(c.saturation), True, clip)
    rng = np.random.default_rng(2)
    n = arm2.nv
    for k in range(30):
        t = 0.37 * k
        y = rng.normal(size=3 * n) * (4.0 if k % 5 == 0 else 0.3)
        qd, vd, ad = tr.evaluate(t)
        tau = pin.rnea(arm2.model, arm2.data, y[:n], vd, ad)
        out = np.empty(3 * n)
        kernels.rhs_feedback(tau, y, qd, vd, p, out, fl)
        out[n : 2 * n] = pin.aba(arm2.model, arm2.data, y[:n], y[n : 2 * n], tau)
        ref = loop(t, y)
        if c.saturation.name == "linear":
            np.testing.assert_array_equal(out, ref)
        else:
            np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-12)


def test_compiled_continuous_runs_agree(arm2, monkeypatch) -> None:
    pytest.importorskip("numba")
    from boundtrack.sim import continuous
    from boundtrack.sim.continuous import ClosedLoop

    c = controller(arm2, "liu_zhu")
    tr = bt.paper_trajectory()
    assert ClosedLoop(c, tr)._kernel is None  # two joints: the kernel's source on floats
    monkeypatch.setattr(continuous, "SCALAR_MAX_DOF", 1)  # as for an arm of 13 joints or more
    assert ClosedLoop(c, tr)._kernel is not None

    class Same(bt.TrackingController):  # a subclass that keeps Eq. (14) keeps the kernel
        pass

    class Mine(bt.TrackingController):  # a subclass that changes Eq. (14): no kernel for it
        def feedback(self, e, xi):  # noqa: ANN001, ANN202
            return 2.0 * super().feedback(e, xi)

    assert ClosedLoop(Same(arm2, c.gains, "atan"), tr)._kernel is not None
    assert ClosedLoop(Mine(arm2, c.gains, "atan"), tr)._kernel is None
    fast = bt.simulate(c, tr, 2.0, q0=[0.2, -0.3])
    numpy_path(monkeypatch)
    monkeypatch.setattr(continuous, "SCALAR_MAX_DOF", 0)  # not even the floats: numpy's calls
    slow = bt.simulate(c, tr, 2.0, q0=[0.2, -0.3])
    # LSODA may take other steps after a last-bit difference; both meet its tolerances
    np.testing.assert_allclose(fast.e, slow.e, rtol=0, atol=1e-7)
    np.testing.assert_allclose(bt.metrics.rms(fast), bt.metrics.rms(slow), rtol=1e-6)


def test_a_kernel_that_cannot_be_cached_or_compiled_leaves_the_numpy_path() -> None:
    calls = []

    class FakeDispatcher:
        def __init__(self, fn, cache: bool) -> None:
            self.fn, self.cache = fn, cache

        def compile(self, signature: str) -> None:
            calls.append((self.cache, signature))
            if self.cache or fail_all:
                raise RuntimeError("cannot cache function: no locator available")

    class FakeNumba:
        @staticmethod
        def njit(cache: bool = False, nogil: bool = False, inline: str = "never"):  # noqa: ANN205
            return lambda fn: FakeDispatcher(fn, cache)

    fail_all = False
    k = kernels._compile(FakeNumba, kernels.tick_feedback, kernels.SIGNATURES["tick"])
    assert isinstance(k, FakeDispatcher) and k.cache is False  # compiled without the disk cache
    assert [c for c, _ in calls] == [True, False]
    fail_all = True
    assert kernels._compile(FakeNumba, kernels.tick_feedback, kernels.SIGNATURES["tick"]) is None


def test_a_continuous_run_on_a_few_joints_does_not_load_numba() -> None:
    # the floats path needs no compiled kernel: numba's import and load (~1 s) are spared, in
    # `boundtrack reproduce` and every continuous run of the CLI on arms of up to 12 joints
    code = ("import sys, boundtrack as bt\n"
            "arm = bt.load_robot('direct_drive_2dof')\n"
            "g = bt.Gains.for_robot(arm, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2],"
            " u=500)\n"
            "c = bt.make_controller('liu_zhu', arm, g)\n"
            "run = bt.simulate(c, bt.paper_trajectory(), 0.5, q0=[0.2, -0.3])\n"
            "assert run.t[-1] == 0.5, run.t[-1]\n"
            "print('numba' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "BOUNDTRACK_NUMBA": "1"})
    assert out.stdout.strip() == "False"
