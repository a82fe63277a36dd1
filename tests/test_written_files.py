"""Files boundtrack writes say what was run: a written experiment loads the same arm (by its
path, not by a name a catalog arm shares) and the same numbers; a replay never swaps the run's
URDF for a catalog arm of the same name."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack import viewer
from boundtrack.cli.main import main
from boundtrack.experiment.config import load_experiment
from boundtrack.sim.run import RUN_ARRAYS, load_run

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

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


# -- output paths are checked before the work -----------------------------------------------------

SWEEP = """
[sweep]
name = "paths"

[setup]
duration = 0.1

[setup.robot]
name = "direct_drive_2dof"

[base]
kp = [4.5, 4.0]
kd = [1.5, 0.5]
"""

#: (command line with {file}, {dir}, {ro}, {run}, {sweep} to fill in, what stderr must say).
BAD_OUTPUTS = {
    "track_out_folder": (["track", "--robot", "direct_drive_2dof", "--out", "{dir}"],
                         "--out {dir}: give a name ending in .npz, like adir.npz"),
    "track_out_folder_npz": (["track", "--robot", "direct_drive_2dof", "--out", "{dir_npz}"],
                             "--out {dir_npz}: is a folder, not a regular file"),
    "track_out_under_a_file": (["track", "--robot", "direct_drive_2dof", "--out",
                                "{file}/run.npz"],
                               "--out {file}/run.npz: {file} is a file, not a folder, so "
                               "nothing can be written under it"),
    "track_out_suffix": (["track", "--robot", "direct_drive_2dof", "--out", "{tmp}/run.txt"],
                         "--out {tmp}/run.txt: give a name ending in .npz, like run.npz"),
    "track_out_read_only": (["track", "--robot", "direct_drive_2dof", "--out",
                             "{ro}/new/run.npz"],
                            "--out {ro}/new/run.npz: cannot write in the folder {ro} (where "
                            "{ro}/new would be created): permission denied"),
    "track_out_in_proc": (["track", "--robot", "direct_drive_2dof", "--out",
                           "/proc/boundtrack/run.npz"],
                          "--out /proc/boundtrack/run.npz: cannot write in the folder /proc"),
    "track_write_config_folder": (["track", "--robot", "direct_drive_2dof", "--write-config",
                                   "{dir_toml}", "--out", "{tmp}/run.npz"],
                                  "--write-config {dir_toml}: is a folder, not a regular file"),
    "track_write_config_suffix": (["track", "--robot", "direct_drive_2dof", "--write-config",
                                   "{tmp}/x.json", "--out", "{tmp}/run.npz"],
                                  "--write-config {tmp}/x.json: give a name ending in .toml"),
    "track_plot_read_only": (["track", "--robot", "direct_drive_2dof", "--plot", "--out",
                              "{ro}/run.npz"], "cannot write in the folder {ro}"),
    "reproduce_out_a_file": (["reproduce", "--out", "{file}"],
                             "--out {file}: is a file, not a folder; give a folder"),
    "reproduce_out_holds_a_folder_fig1": (["reproduce", "--out", "{dir}"],
                                          "--out {dir}/fig1.png: is a folder, not a regular"),
    "reproduce_out_read_only": (["reproduce", "--out", "{ro}/paper"],
                                "--out {ro}/paper: cannot write in the folder {ro}"),
    "certify_design_suffix": (["certify", "--robot", "direct_drive_2dof", "--design", "--out",
                               "{tmp}/gains.txt"], "--out {tmp}/gains.txt: give a name "
                                                   "ending in .toml"),
    "certify_json_folder": (["certify", "--robot", "direct_drive_2dof", "--json", "{dir_json}"],
                            "--json {dir_json}: is a folder, not a regular file"),
    "view_html_suffix": (["view", "{run}", "--html", "{tmp}/page.txt"],
                         "--html {tmp}/page.txt: give a name ending in .html or .htm"),
    "view_screenshot_under_a_file": (["view", "{run}", "--screenshot", "{file}/x.png"],
                                     "--screenshot {file}/x.png: {file} is a file, not a folder"),
    "sweep_out_a_file": (["sweep", "{sweep}", "--out", "{file}", "--workers", "0"],
                         "--out {file}: is a file, not a folder"),
    "sweep_out_read_only": (["sweep", "{sweep}", "--out", "{ro}/s", "--workers", "0"],
                            "--out {ro}/s: cannot write in the folder {ro}"),
}

#: The work each command must not start before its output paths are checked.
WORK = {
    "track": "boundtrack.experiment.config.Experiment.run",
    "reproduce": "boundtrack.paper.study.run_study",
    "certify": "boundtrack.cli.certify.bound_feedforward",
    "view": "boundtrack.viewer.build_scene",
    "sweep": "boundtrack.sweep.runner.member_factory",
}


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in root.rglob("*")}


@pytest.mark.parametrize("case", sorted(BAD_OUTPUTS))
def test_output_paths_are_checked_before_the_work(case, tmp_path, monkeypatch, capsys):
    argv, expected = BAD_OUTPUTS[case]
    names = {"tmp": tmp_path, "file": tmp_path / "afile", "dir": tmp_path / "adir",
             "dir_npz": tmp_path / "adir.npz", "dir_toml": tmp_path / "adir.toml",
             "dir_json": tmp_path / "adir.json", "ro": tmp_path / "readonly",
             "run": tmp_path / "given" / "run.npz", "sweep": tmp_path / "given" / "s.toml"}
    (tmp_path / "afile").write_text("a file\n")
    for d in ("adir", "adir.npz", "adir.toml", "adir.json", "readonly", "adir/fig1.png"):
        (tmp_path / d).mkdir()
    (tmp_path / "given").mkdir()
    _run_of(URDF, tmp_path / "given")
    (tmp_path / "given" / "s.toml").write_text(SWEEP)
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: (
        False if Path(p) == names["ro"] else real_access(p, mode, **kw)))
    monkeypatch.setattr(WORK[argv[0]],
                        lambda *a, **k: pytest.fail(f"{argv[0]} started before its paths"))
    argv = [a.format(**names) for a in argv]
    before = _snapshot(tmp_path)
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert expected.format(**names) in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert _snapshot(tmp_path) == before  # nothing created, nothing changed


def test_a_full_disk_after_the_run_keeps_it_in_the_temp_folder(tmp_path, monkeypatch, capsys):
    import errno

    from boundtrack.sim.run import Run

    real_save = Run.save

    def full_disk(self, path):  # type: ignore[no-untyped-def]
        if Path(path).parent == tmp_path:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_save(self, path)

    monkeypatch.setattr(Run, "save", full_disk)
    out = tmp_path / "run.npz"
    assert main(["track", "--robot", "direct_drive_2dof", "--duration", "0.2", "--out", str(out),
                 "--no-progress"]) == 3
    err = capsys.readouterr().err
    found = re.search(r"run\.npz: could not be written \(No space left on device\), so the run "
                      r"went to (\S+\.npz) instead: move it where you want it", err)
    assert found, err
    kept = Path(found.group(1))
    try:
        assert kept.parent == Path(tempfile.gettempdir()) and not out.exists()
        run = load_run(kept)
        assert run.t[-1] == pytest.approx(0.2) and run.metadata["robot"] == "direct_drive_2dof"
    finally:
        kept.unlink()


def test_a_full_disk_after_reproduce_keeps_the_folder(tmp_path, monkeypatch, capsys):
    import errno

    import boundtrack.paper.table2 as table2

    real = table2.write_text_atomic

    def full_disk(path, text):  # type: ignore[no-untyped-def]
        if Path(path).parent == tmp_path / "paper":
            raise OSError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real(path, text)

    monkeypatch.setattr(table2, "write_text_atomic", full_disk)
    assert main(["reproduce", "--duration", "0.05", "--out", str(tmp_path / "paper"),
                 "--no-progress"]) == 3
    err = capsys.readouterr().err
    found = re.search(r"paper: could not be written \(Permission denied\), so the tables, "
                      r"figures and runs went to (\S+) instead", err)
    assert found, err
    kept = Path(found.group(1))
    try:
        assert {p.name for p in kept.iterdir()} >= {"table2.csv", "fig5.png", "runs"}
        assert load_run(kept / "runs" / "liu_zhu.npz").t[-1] == pytest.approx(0.05)
    finally:
        shutil.rmtree(kept)


@pytest.mark.parametrize("option,name", [("--json", "cert.json"), ("--out", "designed.toml")])
def test_a_full_disk_after_certify_keeps_the_result(option, name, tmp_path, monkeypatch, capsys):
    import errno

    import boundtrack.cli.certify as certify_cli

    real = certify_cli.write_text_atomic

    def full_disk(path, text):  # type: ignore[no-untyped-def]
        if Path(path).parent == tmp_path:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, text)

    monkeypatch.setattr(certify_cli, "write_text_atomic", full_disk)
    out = tmp_path / name
    args = ["certify", str(EXAMPLES / "paper_2dof.toml"), option, str(out)]
    assert main(args + (["--design"] if option == "--out" else [])) == 3
    err = capsys.readouterr().err
    found = re.search(rf"{re.escape(name)}: could not be written \(No space left on device\), "
                      r"so the \w[\w ]* went to (\S+) instead", err)
    assert found, err
    kept = Path(found.group(1))
    try:
        assert kept.parent == Path(tempfile.gettempdir()) and not out.exists()
        if option == "--json":
            assert json.loads(kept.read_text())["certified"] is True
        else:  # the kept file still finds its URDF and loads
            assert load_experiment(kept).robot.name == "direct_drive_2dof"
    finally:
        kept.unlink()
