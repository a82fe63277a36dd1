"""Values that would be accepted but wrong, or would allocate without bound, are refused up front.

Each test fails on a build that checks nothing before simulating: a run that asks for terabytes,
a duration shorter than one period, an output rate that leaves one sample, a trajectory whose
samples on the checking grid look fine while it leaves the limits between them.
"""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.control.trajectories import MAX_GRID_POINTS, check_limits, time_grid
from boundtrack.sim.budget import MAX_RUN_BYTES, check_samples, run_bytes
from boundtrack.sim.sampled import simulate_sampled


@pytest.fixture
def liu_zhu(arm2: bt.Robot, paper_gains: bt.Gains) -> bt.TrackingController:
    return bt.make_controller("liu_zhu", arm2, paper_gains)


def test_a_run_that_would_not_fit_is_refused_before_allocating(liu_zhu) -> None:
    tr = bt.paper_trajectory()
    with pytest.raises(bt.InputError, match=r"largest duration that fits at this rate is"):
        simulate_sampled(liu_zhu, tr, 10.0, rate=1e9)
    with pytest.raises(bt.InputError, match=r"output rate of 1e\+09 Hz"):
        bt.simulate(liu_zhu, tr, 10.0, rate=1e9)
    with pytest.raises(bt.InputError, match=r"largest duration"):
        bt.simulate_batch(liu_zhu, tr, 1e9, 2, record=False)


def test_the_largest_duration_named_fits() -> None:
    """The duration the message names is one that passes, and a little more does not."""
    n, rate = 7, 1000.0
    fits = (MAX_RUN_BYTES / run_bytes(1.0, n) - 1.0) / rate
    assert check_samples(0.999 * fits, rate, n) > 0
    with pytest.raises(bt.InputError):
        check_samples(1.001 * fits, rate, n)
    # 7 (samples, n) float64 arrays and the times: 8 bytes x (7 n + 1) per sample, by hand
    assert run_bytes(1000.0, 2) == 1000.0 * 15 * 8


@pytest.mark.parametrize("duration,rate", [(1e-300, 1000.0), (10.0, 1e-300), (0.0004, 1000.0)])
def test_shorter_than_one_period_is_refused(liu_zhu, duration, rate) -> None:
    with pytest.raises(bt.InputError, match="shorter than one period"):
        simulate_sampled(liu_zhu, bt.paper_trajectory(), duration, rate=rate)


def test_an_output_grid_of_one_sample_is_refused(liu_zhu) -> None:
    """output_rate = 1e-9 used to return a one-sample run with NaN metrics."""
    with pytest.raises(bt.InputError, match="shorter than one period"):
        bt.simulate(liu_zhu, bt.paper_trajectory(), 0.1, rate=1e-9)


def test_a_run_shorter_than_one_period_names_the_rate_to_change(liu_zhu) -> None:
    """The fix names the rate the run has: a continuous run's output rate, a sampled one's
    control rate (0.5 ms at 1 kHz: 2 kHz records one period)."""
    with pytest.raises(bt.InputError) as info:
        bt.simulate(liu_zhu, bt.paper_trajectory(), 0.0005)
    assert "with an output rate of 1000 Hz" in str(info.value)
    assert "or an output rate of at least 2000 Hz" in str(info.value)
    with pytest.raises(bt.InputError) as info:
        simulate_sampled(liu_zhu, bt.paper_trajectory(), 0.0004)
    assert "or a control rate of at least 2500 Hz" in str(info.value)


def test_a_continuous_run_ends_and_says_it_ends_at_its_last_sample(liu_zhu, monkeypatch) -> None:
    """0.3333 s at 1 kHz: the output grid's last sample is 0.333 s, where the run ends, by both
    of its paths, and which it records as its duration (a sampled run records its periods)."""
    from boundtrack.sim import continuous

    whole = bt.simulate(liu_zhu, bt.paper_trajectory(), 0.3333)
    assert whole.t[-1] == pytest.approx(0.333, abs=1e-15)
    assert whole.metadata["duration"] == whole.t[-1]
    monkeypatch.setattr(continuous, "_integrate_whole", lambda *args: None)
    stepped = bt.simulate(liu_zhu, bt.paper_trajectory(), 0.3333)
    assert stepped.metadata["duration"] == stepped.t[-1] == whole.t[-1]
    np.testing.assert_allclose(stepped.q, whole.q, rtol=0, atol=1e-8)  # [rad]
    sampled = simulate_sampled(liu_zhu, bt.paper_trajectory(), 0.3333)
    assert sampled.metadata["duration"] == sampled.t[-1] == pytest.approx(0.333)


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_track_refuses_a_run_shorter_than_one_period_before_printing_its_setting(
        mode, capsys) -> None:
    from boundtrack.cli.main import main

    assert main(["track", "--robot", "direct_drive_2dof", "--duration", "0.0001", "--mode",
                 mode, "--no-progress"]) == 2
    out, err = capsys.readouterr()
    assert out == ""  # no setting printed for a run that does not start
    rate = "an output rate" if mode == "continuous" else "a control rate"
    assert "shorter than one period" in err and f"or {rate} of at least 10000 Hz" in err


def test_a_checking_grid_too_long_is_refused_not_allocated() -> None:
    with pytest.raises(bt.TrajectoryError, match="longest duration checked"):
        time_grid(1e9)
    assert time_grid((MAX_GRID_POINTS - 1) * 1e-3).size == MAX_GRID_POINTS


def test_a_fast_sinusoid_between_grid_samples_is_refused(arm2) -> None:
    """A 1 kHz sinusoid, cos-phased so that every 1 ms sample has q̇d = 0: its speed
    A w = 0.1 x 2 pi 1000 = 628 rad/s is above the limits, between the samples."""
    w = 2 * np.pi * 1000.0
    fast = bt.Sinusoid(center=[0.0, 0.0], amplitude=[0.1, 0.0], omega=[w, 1.0],
                       phase=[np.pi / 2, 0.0])
    _, qd, _ = fast.evaluate_many(time_grid(1.0))
    assert np.max(np.abs(qd[:, 0])) < 1e-6 * 628  # the grid sees (almost) nothing
    assert arm2.velocity_limit[0] < 628
    with pytest.raises(bt.TrajectoryError, match=r"joint1.*may exceed its velocity limit"):
        check_limits(arm2, fast, 1.0)


def test_a_slow_trajectory_inside_the_limits_passes(arm2) -> None:
    check_limits(arm2, bt.paper_trajectory(), 10.0)


# -- the CLI's one mapping of failures to statuses ------------------------------------------------


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    from boundtrack.cli.main import main

    status = main(argv)
    return status, capsys.readouterr().err


def test_a_toml_nested_too_deeply_is_bad_input(tmp_path, capsys) -> None:
    path = tmp_path / "deep.toml"
    path.write_text("[robot]\nname = 'direct_drive_2dof'\n[initial]\nq0 = " + "[" * 100_000
                    + "]" * 100_000 + "\n")
    status, err = _cli(["track", str(path)], capsys)
    assert status == 2 and "nested too deeply" in err and str(path) in err
    assert "Traceback" not in err


@pytest.mark.parametrize("exc,status,text", [
    (MemoryError("Unable to allocate 7 TiB"), 3, "out of memory"),
    (PermissionError(13, "Permission denied", "/x/exp.toml"), 3, "/x/exp.toml: Permission denied"),
    (IsADirectoryError(21, "Is a directory", "/x/out"), 3, "/x/out: Is a directory"),
    (RecursionError("maximum recursion depth exceeded"), 2, "nested too deeply"),
    (TypeError("unhashable type: 'list'"), 3, "unexpected TypeError: unhashable type"),
    (ValueError("math domain error"), 3, "unexpected ValueError"),
    (KeyboardInterrupt(), 130, "interrupted"),
    (bt.CheckFailed("joint1: bound 130 N.m > 120 N.m"), 1, "bound 130"),
])
def test_every_failure_is_one_line_and_a_status(exc, status, text) -> None:
    from boundtrack.cli.main import describe_failure

    lines, code = describe_failure(exc)
    assert code == status and len(lines) == 1 and text in lines[0]
    if not isinstance(exc, bt.CheckFailed):
        assert code != 1  # 1 means "a check did not hold", never "crashed"


def test_run_repr_is_one_short_line(liu_zhu) -> None:
    run = simulate_sampled(liu_zhu, bt.paper_trajectory(), 0.05)
    text = repr(run)
    assert "\n" not in text and len(text) < 200 and "array" not in text
    assert "direct_drive_2dof" in text and "liu_zhu" in text and "1000 Hz" in text
    worst = int(np.argmax(np.abs(run.e[-1])))
    assert f"{abs(run.e[-1, worst]):.3g} rad" in text


def _short(text: str) -> None:
    assert "\n" not in text and len(text) < 250 and "array" not in text, text


def test_certificate_repr_is_one_short_line(liu_zhu) -> None:
    cert = bt.certify(liu_zhu, bt.paper_trajectory(), 1.0)
    text = repr(cert)
    _short(text)
    assert "direct_drive_2dof" in text and "certified" in text and "analytic" in text
    j = min(cert.joints, key=lambda x: x.slack / x.tau_max)
    assert f"{j.joint}: bound {j.bound:.4g} of {j.tau_max:.4g} N.m" in text
    tight = bt.certify(liu_zhu.replaced(gains=liu_zhu.gains.scaled(kp=10, kd=10)),
                       bt.paper_trajectory(), 1.0)
    assert f"NOT certified ({', '.join(tight.failing)})" in repr(tight)


def test_metrics_repr_says_units(liu_zhu) -> None:
    run = simulate_sampled(liu_zhu, bt.paper_trajectory(), 0.05)
    m = bt.metrics.evaluate(run)
    text = repr(m)
    _short(text)
    assert f"rms=[{m.rms[0]:.4g}, {m.rms[1]:.4g}] rad" in text
    assert f"peak_torque=[{m.peak_torque[0]:.4g}, {m.peak_torque[1]:.4g}] N.m" in text
    assert "adjusting_time=[" in text and "] s" in text


def test_batch_repr_is_one_short_line(liu_zhu) -> None:
    batch = bt.simulate_batch(liu_zhu, bt.paper_trajectory(), 0.05, 3)
    text = repr(batch)
    _short(text)
    assert "3 members" in text and "liu_zhu" in text and "1000 Hz" in text
    assert f"{float(batch.rms.max()):.3g} rad" in text


def test_controller_repr_names_class_law_and_arm(liu_zhu) -> None:
    assert repr(liu_zhu) == ("TrackingController(name='liu_zhu', robot='direct_drive_2dof', "
                             "saturation='atan')")


def test_track_and_certify_without_an_experiment_say_what_is_needed(capsys) -> None:
    for command in ("track", "certify"):
        status, err = _cli([command], capsys)
        assert status == 2 and "an experiment is needed" in err and "--robot NAME" in err
    status, err = _cli(["track", "examples/paper_2dof.toml", "--robot", "ur5"], capsys)
    assert status == 2 and "not both" in err


def test_a_file_of_another_kind_is_named_with_the_command_that_reads_it(capsys) -> None:
    status, err = _cli(["sweep", "examples/paper_2dof.toml", "--out", "/nonexistent/x"], capsys)
    assert status == 2 and "is an experiment file" in err and "boundtrack track" in err
    for command in ("track", "certify"):
        status, err = _cli([command, "examples/sweep_robust_2dof.toml"], capsys)
        assert status == 2 and "is a sweep file" in err and "boundtrack sweep" in err
    status, err = _cli(["view", "examples/paper_2dof.toml"], capsys)
    assert status == 2 and "not a run" in err and "boundtrack track" in err


def test_track_json_reports_metrics_units_bound_and_files(tmp_path, capsys) -> None:
    import json

    out, report = tmp_path / "r.npz", tmp_path / "r.json"
    status, _ = _cli(["track", "examples/paper_2dof.toml", "--duration", "0.2", "--out", str(out),
                      "--json", str(report), "--no-progress"], capsys)
    assert status == 0
    doc = json.loads(report.read_text())
    run = bt.load_run(out)
    assert doc["robot"] == "direct_drive_2dof" and doc["files"] == [str(out)]
    joints = doc["joints"]
    assert joints["joint1"]["unit"] == "rad" and joints["joint2"]["effort_unit"] == "N.m"
    # the figures are the run's own, by an independent computation from the saved arrays
    peak = np.max(np.abs(run.tau), axis=0)
    assert doc["joints"]["joint2"]["peak_torque"] == pytest.approx(float(peak[1]), rel=1e-12)
    assert doc["joints"]["joint1"]["final_error"] == pytest.approx(float(run.e[-1, 0]), rel=1e-12)
    assert doc["gains"]["kp"] == [4.5, 4.0]
    assert len(doc["certified_bound"]) == 2


def test_track_json_path_is_checked_before_the_run(tmp_path, capsys) -> None:
    out = tmp_path / "r.npz"
    status, err = _cli(["track", "examples/paper_2dof.toml", "--duration", "0.2", "--out", str(out),
                        "--json", str(tmp_path / "r.txt"), "--no-progress"], capsys)
    assert status == 2 and "--json" in err and not out.exists()


@pytest.mark.parametrize("setting,words", [
    ({"tolerances": lambda: bt.Tolerances(rtol=float("nan"))}, "Tolerances rtol"),
    ({"tolerances": lambda: bt.Tolerances(rtol=0.0, atol=0.0)}, "Tolerances rtol"),
    ({"tolerances": lambda: bt.Tolerances(atol=-1e-12)}, "Tolerances atol [rad, rad/s]"),
    ({"max_velocity": float("nan")}, "max_velocity [rad/s]"),
    ({"max_velocity": 0.0}, "max_velocity [rad/s]"),
    ({"max_steps": 0}, "max_steps"),
    ({"max_steps": 100.5}, "max_steps"),
])
def test_integrator_settings_are_checked_before_the_run(liu_zhu, setting, words) -> None:
    """A NaN tolerance returned a wrong run in 18 huge steps, a NaN speed limit switched the
    divergence check off, zero tolerances or steps failed mid-run: all bad input now."""
    with pytest.raises(bt.InputError) as info:
        kwargs = {k: v() if callable(v) else v for k, v in setting.items()}
        bt.simulate(liu_zhu, bt.paper_trajectory(), 0.05, **kwargs)
    assert words in str(info.value) and info.value.exit_status == 2


def test_no_speed_limit_is_infinity(liu_zhu) -> None:
    run = bt.simulate(liu_zhu, bt.paper_trajectory(), 0.05, max_velocity=float("inf"),
                      max_steps=1e6)
    assert run.success and run.t[-1] == pytest.approx(0.05)
