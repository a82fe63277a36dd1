"""Files and folders named on the command line and in experiment and sweep files."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import boundtrack as bt
from boundtrack.cli.args import build_parser
from boundtrack.cli.main import main
from boundtrack.experiment.config import robot_arguments

DATA = Path(__file__).parent / "data"


@pytest.fixture
def home(tmp_path, monkeypatch) -> Path:
    """A home folder of its own, holding ``arms/scara.urdf`` (3 joints: j1, j2, quill)."""
    folder = tmp_path / "home"
    (folder / "arms").mkdir(parents=True)
    shutil.copy(DATA / "scara.urdf", folder / "arms" / "scara.urdf")
    monkeypatch.setenv("HOME", str(folder))
    return folder


# -- ~ is the home folder ------------------------------------------------------------------------


def test_tilde_in_an_experiment_file_is_the_home_folder(home, tmp_path):
    (home / "pkgs").mkdir()
    (home / "w.csv").write_text("t,j1,j2,quill\n0,0,0,0.1\n2,0.2,-0.2,0.1\n")
    toml = tmp_path / "work" / "e.toml"
    toml.parent.mkdir()
    toml.write_text('duration = 2.0\n[robot]\npath = "~/arms/scara.urdf"\n'
                    'package_dirs = ["~/pkgs"]\n'
                    '[trajectory]\ntype = "spline"\ncsv = "~/w.csv"\n'
                    '[gains]\nkp = 5.0\nkd = 1.0\n')
    ex = bt.load_experiment(toml)
    assert Path(ex.robot.source) == home / "arms" / "scara.urdf"
    assert ex.robot_spec["path"] == str(home / "arms" / "scara.urdf")
    assert ex.robot_spec["package_dirs"] == [str(home / "pkgs")]
    assert ex.trajectory_spec["csv"] == str(home / "w.csv")
    assert ex.trajectory.evaluate(2.0)[0][0] == pytest.approx(0.2)


def test_tilde_in_a_robot_table_read_by_sweep_files_too(home, tmp_path):
    target, options = robot_arguments({"path": "~/arms/scara.urdf"}, "s.toml", tmp_path,
                                      section="setup.robot")
    assert target == str(home / "arms" / "scara.urdf") and options == {}


def test_tilde_in_command_line_paths(home):
    parse = build_parser().parse_args
    a = parse(["track", "~/e.toml", "--out=~/r.npz", "--json", "~/r.json",
               "--write-config", "~/w.toml"])
    assert (a.config, a.out, a.json, a.write_config) == (
        home / "e.toml", home / "r.npz", home / "r.json", home / "w.toml")
    a = parse(["track", "--robot", "~/arms/scara.urdf"])
    assert a.robot == str(home / "arms" / "scara.urdf")
    a = parse(["certify", "--robot", "ur5", "--design", "--out", "~/d.toml", "--json", "~/c.json"])
    assert (a.robot, a.out, a.json) == ("ur5", home / "d.toml", home / "c.json")
    a = parse(["view", "~/r.npz", "--robot=~/arms/scara.urdf", "--html", "~/v.html",
               "--screenshot", "~/v.png"])
    assert (a.run, a.robot, a.html, a.screenshot) == (
        home / "r.npz", str(home / "arms" / "scara.urdf"), home / "v.html", home / "v.png")
    a = parse(["plot", "~/a.npz", "~/b.npz", "--out", "~/figs"])
    assert (a.runs, a.out) == ([home / "a.npz", home / "b.npz"], home / "figs")
    a = parse(["sweep", "~/s.toml", "--out", "~/sw"])
    assert (a.file, a.out) == (home / "s.toml", home / "sw")
    a = parse(["compare", "--robot", "ur5", "--out", "~/cmp"])
    assert a.out == home / "cmp"
    a = parse(["reproduce", "--out", "~/paper"])
    assert a.out == home / "paper"
    a = parse(["robots", "~/arms/scara.urdf"])
    assert a.name == str(home / "arms" / "scara.urdf")
    assert parse(["robots", "ur5"]).name == "ur5"  # names are kept as given


def test_robots_reads_a_urdf_under_the_home_folder(home, capsys):
    assert main(["robots", "~/arms/scara.urdf"]) == 0
    assert "robot 'scara' (3 DOF)" in capsys.readouterr().out
