"""ODEPACK's driver loaded on its own (boundtrack.sim.odepack) is scipy.integrate.odeint, bit for
bit, and a run does not import scipy.integrate."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import odeint as scipy_odeint

import boundtrack as bt
from boundtrack.paper import study
from boundtrack.sim import odepack
from boundtrack.sim.continuous import ClosedLoop


@pytest.fixture(scope="module")
def paper_loop() -> ClosedLoop:
    robot = bt.load_robot("direct_drive_2dof")
    ctrl = bt.make_controller("liu_zhu", robot, study.paper_gains(robot, "liu_zhu"))
    return ClosedLoop(ctrl, bt.paper_trajectory())


def _y0() -> np.ndarray:
    return np.zeros(6)


def test_the_extension_loads_here() -> None:
    # the fast path is the one taken with this project's scipy (else the test below is moot)
    assert odepack._extension() is not None


def test_same_states_and_counters_as_scipy_odeint(paper_loop: ClosedLoop) -> None:
    t = np.linspace(0.0, 2.0, 2001)
    y, info, reached = odepack.odeint(paper_loop, _y0(), t, rtol=1e-10, atol=1e-12,
                                      mxstep=100_000)
    ref, ref_info = scipy_odeint(paper_loop, _y0(), t, tfirst=True, rtol=1e-10, atol=1e-12,
                                 full_output=True, mxstep=100_000)
    assert reached
    assert np.array_equal(y, ref)  # the same compiled LSODA with the same arguments
    for key in ("nst", "nfe", "nje", "mused"):
        assert np.array_equal(info[key], ref_info[key])


def test_scipy_wrapper_serves_where_the_extension_does_not_load(
        monkeypatch: pytest.MonkeyPatch, paper_loop: ClosedLoop) -> None:
    t = np.linspace(0.0, 0.5, 501)
    fast = odepack.odeint(paper_loop, _y0(), t, rtol=1e-9, atol=1e-11, mxstep=100_000)
    monkeypatch.setattr(odepack.importlib.machinery, "EXTENSION_SUFFIXES", [".nowhere"])
    monkeypatch.setattr(odepack, "_EXTENSION", [])
    assert odepack._extension() is None  # no file: the wrapper instead
    slow = odepack.odeint(paper_loop, _y0(), t, rtol=1e-9, atol=1e-11, mxstep=100_000)
    assert slow[2] and np.array_equal(fast[0], slow[0])


def test_an_extension_that_integrates_wrongly_is_not_used(monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    def wrong(module, func, y0, t, rtol, atol, mxstep):  # noqa: ANN001, ANN202
        return np.zeros((t.size, y0.size)), {}, odepack.SUCCESS

    monkeypatch.setattr(odepack, "_call", wrong)
    assert odepack._load() is None


@pytest.mark.parametrize("fast", [True, False])
def test_a_run_that_does_not_reach_the_end_says_so(monkeypatch: pytest.MonkeyPatch,
                                                   fast: bool) -> None:
    if not fast:
        monkeypatch.setattr(odepack, "_EXTENSION", [None])
    # y' = y^2 from y(0) = 1 blows up at t = 1: LSODA cannot pass it in 1000 steps
    t = np.array([0.0, 2.0])
    _, _, reached = odepack.odeint(lambda t, y: y * y, np.array([1.0]), t, rtol=1e-8,
                                   atol=1e-10, mxstep=1000)
    assert not reached
    y, _, reached = odepack.odeint(lambda t, y: -y, np.array([1.0]), t, rtol=1e-10,
                                   atol=1e-12, mxstep=1000)
    assert reached and math.isclose(y[-1, 0], math.exp(-2.0), rel_tol=1e-8)


def test_a_continuous_run_does_not_import_scipy_integrate() -> None:
    code = ("import sys, numpy as np, boundtrack as bt\n"
            "r = bt.load_robot('direct_drive_2dof')\n"
            "c = bt.make_controller('liu_zhu', r, bt.Gains.for_robot(r, kp=(4.5, 4), kd=(1.5, 0.5),"
            " ke=(3, 2), kxi=(3, 2), u=(500, 500)))\n"
            "run = bt.simulate(c, bt.paper_trajectory(), 0.5)\n"
            "assert run.success\n"
            "print('scipy.integrate' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
