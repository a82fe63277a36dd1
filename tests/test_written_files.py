"""Files boundtrack writes say what was run: a written experiment loads the same arm (by its
path, not by a name a catalog arm shares) and the same numbers; a replay never swaps the run's
URDF for a catalog arm of the same name."""

from __future__ import annotations

import hashlib
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack import viewer
from boundtrack.cli.main import main
from boundtrack.experiment.config import load_experiment
from boundtrack.sim.run import RUN_ARRAYS, load_run

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "models" / "direct_drive_2dof.urdf"


def _heavier_arm(path: Path) -> Path:
    """The 2-DOF arm with link2 at 3 kg instead of 2 kg, under the same robot name."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = URDF.read_text()
    assert '<robot name="direct_drive_2dof">' in text and '<mass value="2.0"/>' in text
    path.write_text(text.replace('<mass value="2.0"/>', '<mass value="3.0"/>'))
    return path


def test_write_config_of_a_urdf_path_records_the_path(tmp_path: Path, monkeypatch, capsys):
    arm = _heavier_arm(tmp_path / "models" / "arm.urdf")
    monkeypatch.chdir(tmp_path)
    assert main(["track", "--robot", "models/arm.urdf", "--duration", "0.3", "--out", "a.npz",
                 "--write-config", "configs/x.toml", "--no-progress"]) == 0
    written = tomllib.loads((tmp_path / "configs" / "x.toml").read_text())
    # relative to the config's folder, and not the URDF's robot name (a catalog arm's)
    assert written["robot"] == {"path": "../models/arm.urdf"}
    again = load_experiment(tmp_path / "configs" / "x.toml")
    assert Path(again.robot.source).resolve() == arm.resolve()
    masses = [float(i.mass) for i in again.robot.model.inertias][1:]
    assert masses == [10.0, 3.0]  # the file's links, not the catalog arm's 10 and 2 kg
    monkeypatch.chdir(tmp_path / "configs")  # read back from another folder
    assert main(["track", "x.toml", "--out", "../b.npz", "--no-progress"]) == 0
    a, b = load_run(tmp_path / "a.npz"), load_run(tmp_path / "b.npz")
    for name in ("t", "q", "tau", "xi"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))  # bit for bit
    assert a.metadata["robot_source"] == b.metadata["robot_source"] == str(arm.resolve())


def test_a_named_arm_is_written_by_its_name(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["track", "--robot", "direct_drive_2dof", "--duration", "0.2", "--out", "a.npz",
                 "--write-config", "x.toml", "--no-progress"]) == 0
    assert tomllib.loads(Path("x.toml").read_text())["robot"] == {"name": "direct_drive_2dof"}


def _run_of(urdf: Path, tmp_path: Path) -> Path:
    robot = bt.load_robot(urdf)
    gains = bt.Gains.for_robot(robot, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=1.0, kxi=1.0, u=500.0)
    run = bt.simulate_sampled(bt.make_controller("liu_zhu", robot, gains),
                              bt.paper_trajectory(), 0.05, rate=1000.0)
    return run.save(tmp_path / "run.npz")


def test_view_does_not_replace_a_missing_urdf_by_a_catalog_arm(tmp_path: Path, capsys):
    arm = _heavier_arm(tmp_path / "own" / "arm.urdf")
    path = _run_of(arm, tmp_path)
    run = load_run(path)
    assert run.metadata["robot"] == "direct_drive_2dof"  # the name a catalog arm has too
    assert run.metadata["robot_sha256"] == hashlib.sha256(arm.read_bytes()).hexdigest()
    assert viewer.robot_for_run(run).source == str(arm.resolve())
    os.rename(arm, arm.with_suffix(".moved"))
    assert main(["view", str(path), "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err
    assert f"the run's URDF {arm.resolve()} does not exist here" in err
    assert "--robot direct_drive_2dof if the run was made with the arm 'direct_drive_2dof'" in err
    assert not (tmp_path / "x.html").exists()
    # with an explicit --robot it replays
    assert main(["view", str(path), "--robot", str(arm.with_suffix(".moved")), "--html",
                 str(tmp_path / "x.html")]) == 0
    assert (tmp_path / "x.html").is_file()


def test_view_refuses_a_changed_or_relative_urdf(tmp_path: Path, monkeypatch) -> None:
    arm = _heavier_arm(tmp_path / "arm.urdf")
    run = load_run(_run_of(arm, tmp_path))
    _heavier_arm(arm).write_text(arm.read_text().replace('<mass value="3.0"/>',
                                                         '<mass value="4.0"/>'))
    with pytest.raises(bt.ModelError, match=r"arm.urdf changed since the run was made \(sha256 "):
        viewer.robot_for_run(run)
    # a run of an older version: a relative path and no hash, read from another folder
    meta = dict(run.metadata, robot_source="arm.urdf")
    del meta["robot_sha256"]
    old = bt.Run(**{k: getattr(run, k) for k in RUN_ARRAYS}, metadata=meta)
    monkeypatch.chdir(tmp_path)  # even where a file of that name is
    with pytest.raises(bt.ModelError, match=r"relative path 'arm.urdf', relative to the folder"):
        viewer.robot_for_run(old)
    # a URDF that does not load is said so, not replaced by the catalog arm
    arm.write_text("<robot name='direct_drive_2dof'><link name='a'/>")
    broken = bt.Run(**{k: getattr(run, k) for k in RUN_ARRAYS},
                    metadata=dict(meta, robot_source=str(arm)))
    with pytest.raises(bt.ModelError, match=r"arm.urdf: .*Pass the robot \(CLI: --robot"):
        viewer.robot_for_run(broken)
