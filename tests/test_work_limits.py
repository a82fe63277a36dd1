"""Values that are accepted but would run for hours get a stated range, checked up front:
substeps in 1..1000, a sweep of more than a million members or an hour of work only with
--yes (and an estimate measured on this machine), booleans refused as numbers."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import boundtrack as bt
from boundtrack._checks import MAX_SUBSTEPS, check_substeps
from boundtrack.cli.main import main
from boundtrack.experiment.config import experiment_from_dict
from boundtrack.sweep import budget, load_sweep, run_sweep

EXPERIMENT = {
    "robot": {"name": "direct_drive_2dof"},
    "trajectory": {"type": "paper"},
    "gains": {"kp": [4.5, 4.0], "kd": [1.5, 0.5]},
    "duration": 0.1,
}

SWEEP = """
[sweep]
name = "budget"
samples = {samples}
batch_size = 2

[setup]
duration = 0.1

[setup.robot]
name = "direct_drive_2dof"

[base]
kp = [4.5, 4.0]
kd = [1.5, 0.5]

[random]
mass_error = {{ uniform = [-0.2, 0.2] }}
"""


def test_substeps_have_a_stated_range() -> None:
    assert MAX_SUBSTEPS == 1000
    assert check_substeps(1) == 1 and check_substeps(1000) == 1000
    for bad in (0, 1001, 1e7, 2.5):
        with pytest.raises(bt.InputError, match=r"substeps must be a whole number >= 1 and <= "
                                                r"1000, got"):
            check_substeps(bad)
    data = dict(EXPERIMENT, sampled={"substeps": 10_000_000})
    with pytest.raises(bt.ConfigError, match=r"exp.toml: \[sampled\] substeps must be a whole "
                                             r"number >= 1 and <= 1000, got 10000000"):
        experiment_from_dict(data, where="exp.toml")


def test_a_boolean_q0_is_not_a_number() -> None:
    data = dict(EXPERIMENT, initial={"q0": True})
    with pytest.raises(bt.ConfigError, match=r"exp.toml: \[initial\] q0: True is not a number or "
                                             r"a list of numbers \[rad or m\]; true/false are not "
                                             r"numbers"):
        experiment_from_dict(data, where="exp.toml")


def test_a_billion_members_is_refused_with_an_estimate(tmp_path: Path, capsys) -> None:
    path = tmp_path / "big.toml"
    path.write_text(SWEEP.format(samples="1e9"))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--no-progress"]) == 2
    err = capsys.readouterr().err
    found = re.fullmatch(
        r"boundtrack sweep: error: \S+big.toml: 1,000,000,000 members \(1 grid point x \[sweep\] "
        r"samples = 1,000,000,000\) x 0.1 s would take ~(\S+) hours on this machine with 2 "
        r"worker processes \(measured: 2 members in (\S+) s\); a sweep of more than 1,000,000 "
        r"members runs only when confirmed: give --yes, or lower \[sweep\] samples or the "
        r"\[grid\] lists\n", err)
    assert found, err
    hours, seconds = float(found.group(1)), float(found.group(2))
    # the estimate scales the measured time to every member, shared by the two processes
    assert hours == pytest.approx(seconds / 2 * 1e9 / 2 / 3600, rel=0.06)
    assert not out.exists()


def test_an_hour_of_work_needs_yes(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SWEEP.format(samples=4))
    spec = load_sweep(path)
    # as if these 4 members were an hour's work: measured, refused, then run when confirmed
    monkeypatch.setattr(budget, "MEASURE_ABOVE", 0.0)
    monkeypatch.setattr(budget, "MAX_HOURS", 1e-12)
    with pytest.raises(bt.InputError, match=r"4 members .* would take ~\S+ hours on this machine "
                                            r"with 1 worker process \(measured: 2 members in "
                                            r".* more than 1e-12 hour runs only when confirmed"):
        run_sweep(spec, tmp_path / "out", workers=0, progress=False, report=False)
    assert not (tmp_path / "out").exists()
    done = run_sweep(spec, tmp_path / "out", workers=0, progress=False, report=False, yes=True)
    assert done.table["member"].tolist() == [0, 1, 2, 3]
    monkeypatch.setattr(budget, "MAX_HOURS", 1.0)  # an hour allowed: the same sweep just runs
    again = run_sweep(spec, tmp_path / "again", workers=0, progress=False, report=False)
    assert again.computed == 4
