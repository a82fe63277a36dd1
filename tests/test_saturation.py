"""Properties i)-iii) of every registered saturation, and the registry's behaviour."""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.control.saturation import SATURATIONS, Saturation

X = np.concatenate([np.linspace(-50, 50, 2000), [-1e9, -1e-9, 1e-9, 1e9]])  # no exact 0


@pytest.mark.parametrize("name", sorted(SATURATIONS))
@pytest.mark.parametrize("sigma", [1.0, 2.0, 10.0])
def test_properties(name, sigma):
    sat = SATURATIONS[name]
    s = np.full_like(X, sigma)
    y = sat(X, s)
    d = sat.derivative(X, s)
    # i) monotone increasing: positive derivative where it is representable (|sigma x| <= 20),
    # matching finite differences, and non-decreasing values everywhere
    assert np.all(d[np.abs(sigma * X) <= 20] > 0) and np.all(d >= 0)
    x = np.linspace(-5, 5, 101)
    h = 1e-6
    fd = (sat(x + h, np.full_like(x, sigma)) - sat(x - h, np.full_like(x, sigma))) / (2 * h)
    np.testing.assert_allclose(sat.derivative(x, np.full_like(x, sigma)), fd, rtol=1e-6, atol=1e-8)
    assert np.all(np.diff(sat(np.sort(X), s)) >= 0)
    # ii) sat(x) x >= 0, zero only at x = 0
    assert np.all(y * X > 0)
    assert sat(np.zeros(1), np.ones(1) * sigma)[0] == 0.0
    # iii) |sat| <= p
    assert np.all(np.abs(y) <= sat.p)


@pytest.mark.parametrize("name,p", [("atan", np.pi / 2), ("tanh", 1.0), ("linear", np.inf)])
def test_bounds_p(name, p):
    assert bt.get_saturation(name).p == p


def test_unknown_name_lists_known():
    with pytest.raises(bt.UnknownNameError) as err:
        bt.get_saturation("sigmoid")
    assert "atan" in str(err.value) and "tanh" in str(err.value) and "linear" in str(err.value)


def test_register_custom_and_duplicate():
    sat = Saturation(
        "alg_test",
        lambda x, s: s * x / np.sqrt(1 + (s * x) ** 2),
        lambda x, s: s / (1 + (s * x) ** 2) ** 1.5,
        1.0,
    )
    bt.register_saturation(sat)
    try:
        assert bt.get_saturation("alg_test") is sat
        with pytest.raises(bt.InputError, match="already registered"):
            bt.register_saturation(sat)
    finally:
        SATURATIONS.pop("alg_test")
