"""The TOML that ``track --write-config`` and ``certify --design`` write (tomli-w): every example
experiment and every value an experiment holds reads back equal."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.cli.main import main
from boundtrack.experiment.config import dumps, load_experiment

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: The example experiment files (the sweep files, with their [sweep] table, are another schema).
EXPERIMENTS = sorted(p for p in EXAMPLES.glob("*.toml")
                     if "sweep" not in tomllib.loads(p.read_text()))


def test_the_examples_hold_experiments_and_sweeps():
    assert {p.name for p in EXPERIMENTS} >= {"paper_2dof.toml", "ur5.toml", "panda.toml",
                                             "ur5_waypoints.toml"}
    assert not any(p.name.startswith("sweep_") for p in EXPERIMENTS)


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.name)
def test_every_example_experiment_is_written_and_read_back_equal(path: Path, tmp_path: Path):
    raw = tomllib.loads(path.read_text())
    assert tomllib.loads(dumps(raw)) == raw  # the file's own tables, as written by hand

    ex = load_experiment(path)
    again_path = tmp_path / "again.toml"
    again_path.write_text(ex.to_toml(f"written back from {path.name}"))
    again = load_experiment(again_path)
    assert again.to_dict() == ex.to_dict()  # the whole experiment, floats bit for bit
    assert again.to_toml() == ex.to_toml()


def test_values_that_a_hand_written_writer_gets_wrong_read_back_equal():
    data = {
        "third": 0.1 + 0.2,                      # 0.30000000000000004: 17 digits to be exact
        "tiny": 5e-324,
        "note": 'a "quoted" line\nand a second, \\ and a tab\t',
        "trajectory": {"type": "spline", "csv": "C:\\arms\\wp.csv"},
        "robot": {"locked_joints": {"coude.é": 0.25, "joint 2": -1.0}, "name": "x"},
        "gains": {"kp": {"shoulder_pan_joint": 20.0}, "u": [500.0, 1e-7]},
    }
    assert tomllib.loads(dumps(data)) == data


def test_numpy_values_are_written_as_numbers_and_non_finite_ones_are_refused():
    data = {"duration": np.float64(2.5), "substeps": np.int64(3), "clip": np.bool_(True),
            "gains": {"kp": np.array([4.5, 4.0])}}
    assert tomllib.loads(dumps(data)) == {"duration": 2.5, "substeps": 3, "clip": True,
                                          "gains": {"kp": [4.5, 4.0]}}
    with pytest.raises(bt.ConfigError, match=r"gains\.kd\[1\]: cannot write the non-finite "
                                             r"number nan to TOML"):
        dumps({"gains": {"kd": [1.0, float("nan")]}})
    with pytest.raises(bt.ConfigError, match=r"initial\.q0: cannot write None"):
        dumps({"initial": {"q0": None}})


def test_write_config_and_design_write_files_that_load_back(tmp_path: Path, capsys):
    written = tmp_path / "ur5.toml"
    assert main(["track", "--robot", "ur5", "--duration", "0.05", "--no-progress",
                 "--out", str(tmp_path / "ur5.npz"), "--write-config", str(written)]) == 0
    ex = load_experiment(written)
    np.testing.assert_array_equal(ex.gains.kp, bt.default_experiment("ur5", 0.05).gains.kp)

    designed = tmp_path / "designed.toml"
    assert main(["certify", str(written), "--design", "--out", str(designed)]) == 0
    capsys.readouterr()
    again = load_experiment(designed)
    # the designed gains are read back bit for bit (12 significant digits would not be)
    margin = ex.margin or 0.05
    gains = bt.design_gains(ex.controller(), ex.trajectory, ex.duration, margin=margin)
    np.testing.assert_array_equal(again.gains.kp, gains.kp)
    np.testing.assert_array_equal(again.gains.kd, gains.kd)
    assert again.margin == margin
