"""The linear filter of Eqs. (11)-(13)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import boundtrack as bt


def test_xi_tends_to_edot_for_smooth_e():
    """xi' = U (e' - xi): after the transient xi follows e' with a lag of order e''/U."""
    U = np.array([500.0, 200.0])
    filt = bt.LinearFilter(U)
    e = lambda t: np.array([np.sin(2 * t), 0.3 * np.cos(t)])  # noqa: E731
    edot = lambda t: np.array([2 * np.cos(2 * t), -0.3 * np.sin(t)])  # noqa: E731
    r0 = filt.initial_state(e(0.0), "zero")
    sol = solve_ivp(
        lambda t, r: filt.derivative(filt.output(e(t), r)),
        (0, 2),
        r0,
        rtol=1e-10,
        atol=1e-12,
        dense_output=True,
        method="Radau",
    )
    for t in np.linspace(0.2, 2, 10):
        xi = filt.output(e(t), sol.sol(t))
        # lag bound |e''| / mu: 4/500 and 0.3/200
        assert np.all(np.abs(xi - edot(t)) <= np.array([4 / 500, 0.3 / 200]) * 1.01)


def test_initial_states():
    filt = bt.LinearFilter(np.array([500.0, 500.0]))
    e0 = np.deg2rad([5.0, 10.0])
    np.testing.assert_array_equal(filt.initial_state(e0, "zero"), [0, 0])
    np.testing.assert_allclose(filt.output(e0, filt.initial_state(e0, "zero")), 500 * e0)
    np.testing.assert_allclose(filt.output(e0, filt.initial_state(e0, "steady")), 0, atol=1e-15)
    with pytest.raises(bt.InputError, match="zero, steady"):
        filt.initial_state(e0, "warm")


def test_discrete_step_is_exact_for_held_error():
    filt = bt.LinearFilter(np.array([500.0, 30.0]))
    r, e, h = np.array([1.0, -2.0]), np.array([0.01, 0.2]), 1e-3
    sol = solve_ivp(
        lambda t, rr: filt.derivative(filt.output(e, rr)),
        (0, h),
        r,
        rtol=1e-12,
        atol=1e-14,
        method="Radau",
    )
    np.testing.assert_allclose(filt.discrete_step(r, e, h), sol.y[:, -1], rtol=1e-8)


def test_a_misspelt_initial_state_is_suggested():
    f = bt.LinearFilter(np.array([500.0, 500.0]))
    with pytest.raises(bt.InputError) as info:
        f.initial_state(np.zeros(2), "stedy")
    assert "did you mean 'steady'?" in str(info.value) and "zero, steady" in str(info.value)
    with pytest.raises(bt.InputError) as info:
        f.initial_state(np.zeros(2), "warm")
    assert "did you mean" not in str(info.value)


@pytest.mark.parametrize("u", [[500.0, -1.0], [0.0, 1.0], [1.0, float("nan")], [float("inf")]])
def test_a_filter_gain_that_is_not_a_stable_pole_is_refused(u):
    """mu_i <= 0 or non-finite makes -mu_i no stable pole (or no number): refused at once,
    naming the entry, instead of a filter that grows without bound."""
    with pytest.raises(bt.InputError, match=r"^filter gain U: entry \d is .* 1/s; each mu_i must "
                                            r"be a finite number > 0"):
        bt.LinearFilter(np.array(u))
    assert bt.LinearFilter(np.array([500.0, 1e-3])).derivative(np.ones(2)).tolist() == [500.0,
                                                                                        1e-3]
