"""Each metric on signals with known answers."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

import boundtrack as bt
from boundtrack.analysis import metrics
from boundtrack.sim.run import Run


def _run(t, e, tau=None):
    z = np.zeros_like(e)
    return Run(
        t=t,
        q=z,
        v=z,
        q_des=e,
        qd_des=z,
        e=e,
        xi=z,
        tau=np.zeros_like(e) if tau is None else tau,
        metadata={},
    )


def test_rms_of_a_sine_and_a_constant():
    t = np.linspace(0, 10, 100001)
    e = np.stack([np.sin(2 * np.pi * t), np.full_like(t, 0.5)], axis=1)
    run = _run(t, e)
    np.testing.assert_allclose(metrics.rms(run), [1 / np.sqrt(2), 0.5], rtol=1e-8)
    np.testing.assert_allclose(metrics.rms_norm(run), np.sqrt(0.5 + 0.25), rtol=1e-8)


def test_rms_of_a_run_stopped_at_its_first_sample_is_that_samples_error():
    """A run that failed at once (no time elapsed) has RMS |e(0)| per joint and ||e(0)||, not
    0/0 with a RuntimeWarning."""
    import warnings

    run = _run(np.array([0.0]), np.array([[0.3, -0.4]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(metrics.rms(run), [0.3, 0.4], rtol=1e-15)
        assert metrics.rms_norm(run) == 0.5


def test_adjusting_time_is_the_last_exit_from_the_band():
    t = np.linspace(0, 10, 10001)
    e = np.stack([np.exp(-t), np.where(t < 3, 1.0, 0.0)], axis=1)
    band = 0.01
    at = metrics.adjusting_time(_run(t, e), band)
    assert abs(at[0] - np.log(1 / band)) <= 1e-3
    assert abs(at[1] - 3.0) <= 1e-3
    # still outside at the end -> nan
    assert np.isnan(metrics.adjusting_time(_run(t, np.ones((t.size, 1))), band)[0])


def test_overshoot_is_the_opposite_sign_peak_after_crossing():
    t = np.linspace(0, 10, 10001)
    e1 = np.exp(-t) * np.cos(2 * t)  # starts at +1; most negative value after crossing
    e2 = np.exp(-t)  # never crosses
    run = _run(t, np.stack([e1, e2], axis=1))
    ov = metrics.overshoot(run)
    assert abs(ov[0] - np.max(-e1)) < 1e-12 and ov[0] > 0
    assert ov[1] == 0.0


def test_peak_torque():
    t = np.linspace(0, 1, 11)
    tau = np.stack([np.linspace(-5, 3, 11), np.linspace(1, 2, 11)], axis=1)
    np.testing.assert_array_equal(metrics.peak_torque(_run(t, np.zeros((11, 2)), tau)), [5, 2])


def test_table_says_never_and_none_instead_of_nan(arm2) -> None:  # noqa: ANN001
    """A run too short to settle, with a joint whose error never crosses zero: words, no nan,
    each explained under the table."""
    ex = bt.load_experiment(Path(__file__).resolve().parents[1] / "examples" / "paper_2dof.toml")
    run = replace(ex, duration=0.3).run()
    m = metrics.evaluate(run)
    assert np.isnan(m.adjusting_time).all()
    text = m.table(run.joint_names)
    assert "nan" not in text
    rows = text.splitlines()
    assert all(" never " in r for r in rows[1:3])
    assert "'never': not within the run" in text
    assert m.overshoot[0] == 0.0 and rows[1].split()[2] == "none"
    assert "'none': e_i never crossed zero" in text


def test_rms_of_the_error_norm_is_in_metres_on_an_arm_of_sliders() -> None:
    """Errors of 3 mm and 4 mm on two prismatic joints: ||e|| = 5 mm throughout, so its RMS is
    0.005 m, printed in metres (a mix of revolute and prismatic joints has no single unit)."""
    t = np.linspace(0.0, 1.0, 11)
    e = np.tile([0.003, 0.004], (11, 1))
    run = _run(t, e)
    run.metadata["joint_units"] = ["m", "m"]
    text = metrics.evaluate(run).table(["x", "y"])
    assert "RMS of ||e||: 0.005 m" in text
    run.metadata["joint_units"] = ["rad", "m"]
    assert "(rad and m together)" in metrics.evaluate(run).table(["x", "y"])


def test_adjusting_time_checks_its_band():
    """e_1 = 1 - t, e_2 = 0.5 (1 - t) on [0, 1]: within a band of 0.1 from t = 0.9 and 0.8 (by
    hand); one band for every joint or one per joint; a negative band or a list of another
    length is refused naming it, not broadcast by numpy."""
    import pytest

    t = np.linspace(0.0, 1.0, 1001)
    run = _run(t, np.stack([1.0 - t, 0.5 * (1.0 - t)], axis=1))
    assert np.allclose(metrics.adjusting_time(run, 0.1), [0.9, 0.8], atol=1.5e-3)
    assert np.allclose(metrics.adjusting_time(run, [0.1, 0.25]), [0.9, 0.5], atol=1.5e-3)
    with pytest.raises(bt.InputError, match=r"settling band of joint 'joint1' is -0.1 rad"):
        metrics.adjusting_time(run, -0.1)
    with pytest.raises(bt.InputError, match=r"settling band: has 3 values but the robot has 2"):
        metrics.adjusting_time(run, [0.1, 0.1, 0.1])
