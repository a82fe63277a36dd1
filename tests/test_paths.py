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


def test_tilde_in_a_sweep_files_trajectory_csv(home, tmp_path):
    """A sweep's ``[setup] trajectory`` CSV under ``~`` is read from the home folder (its path
    is resolved for the workers, who may run elsewhere)."""
    from boundtrack.sweep.spec import _setup_trajectory

    (home / "w.csv").write_text("t,j1,j2,quill\n0,0,0,0.1\n2,0.2,-0.2,0.1\n")
    traj = _setup_trajectory({"trajectory": {"type": "spline", "csv": "~/w.csv"}}, tmp_path,
                             "s.toml [setup]")
    assert traj["csv"] == str((home / "w.csv").resolve())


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


# -- package folders must exist ------------------------------------------------------------------


@pytest.mark.parametrize("make, said", [
    (lambda p: None, "no such folder"),
    (lambda p: p.write_text("x"), "is a file, not a folder"),
    (lambda p: p.symlink_to(p), "is a symbolic link loop"),
])
def test_view_refuses_a_package_dir_that_is_not_a_folder(tmp_path, capsys, make, said):
    pkg = tmp_path / "meshes"
    make(pkg)
    with pytest.raises(SystemExit) as stop:
        main(["view", str(tmp_path / "run.npz"), "--package-dir", str(pkg), "--html",
              str(tmp_path / "v.html")])
    assert stop.value.code == 2
    err = capsys.readouterr().err.splitlines()[-1]
    assert f"argument --package-dir: {pkg}: {said}; give a folder" in err
    assert not (tmp_path / "v.html").exists()


def test_view_takes_a_package_dir_that_is_a_folder(tmp_path):
    args = build_parser().parse_args(["view", "r.npz", "--package-dir", str(tmp_path)])
    assert args.package_dir == [tmp_path]


def test_experiment_file_refuses_package_dirs_that_are_not_folders(tmp_path):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "pkgs").mkdir()
    with pytest.raises(bt.ConfigError) as err:
        robot_arguments({"path": "arm.urdf", "package_dirs": ["pkgs", "nope", "afile"]},
                        "e.toml", tmp_path)
    assert str(err.value).startswith(
        f"e.toml: [robot] package_dirs: 'nope' ({tmp_path / 'nope'}): no such folder; "
        f"'afile' ({tmp_path / 'afile'}): is a file, not a folder; give folders that exist")
    _, options = robot_arguments({"path": "arm.urdf", "package_dirs": ["pkgs"]}, "e.toml",
                                 tmp_path)
    assert options["package_dirs"] == [str(tmp_path / "pkgs")]


# -- joint names holding '=' or ',' --------------------------------------------------------------


def test_lock_and_effort_limit_take_joint_names_holding_equals_and_commas(tmp_path, capsys):
    urdf = tmp_path / "odd.urdf"
    urdf.write_text((DATA / "scara.urdf").read_text().replace('"j1"', '"j=1"')
                    .replace('"j2"', '"j,2"'))
    assert main(["certify", "--robot", str(urdf), "--lock", "j,2=0.1",
                 "--effort-limit", "j=1=30,quill=90"]) == 0
    out = capsys.readouterr().out
    assert "scara: 2 joints" in out
    assert [ln.split()[0] for ln in out.splitlines() if ln.endswith("certified")][:2] == [
        "j=1", "quill"]
    assert any(ln.startswith("j=1 ") and " 30  N.m " in ln for ln in out.splitlines())
    assert any(ln.startswith("quill ") and " 90    N " in ln for ln in out.splitlines())


@pytest.mark.parametrize("option, text, said", [
    ("--lock", "a=b=c", "the value 'c' of joint 'a=b' is not a number; a joint name may hold "
     "'=' and ','"),
    ("--lock", "x,y", "'x,y' has no '=value'; a joint name may hold '=' and ','"),
    ("--effort-limit", "a=b=c", "effort_limit = { \"NAME\" = 50.0 }"),
    ("--lock", "x=1,y", "locked_joints = { \"NAME\" = 0.0 }"),
])
def test_joint_names_these_options_cannot_take_are_sent_to_the_file(capsys, option, text, said):
    with pytest.raises(SystemExit) as stop:
        main(["track", "--robot", "direct_drive_2dof", option, text])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}: {text!r}" in err and said in err
    assert "an experiment file's [robot] table" in err


# -- links that lead nowhere, given to read --------------------------------------------------------


def test_a_link_loop_or_a_dangling_link_to_read_is_said_to_be_one(tmp_path):
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    with pytest.raises(bt.ConfigError) as err:
        bt.load_experiment(loop)
    assert str(err.value) == (f"{loop}: is a symbolic link loop; give the path of an experiment "
                              "file (.toml)")
    dangling = tmp_path / "run.npz"
    dangling.symlink_to(tmp_path / "moved" / "run.npz")
    with pytest.raises(bt.InputError) as err:
        bt.load_run(dangling)
    assert str(err.value).startswith(f"{dangling}: is a symbolic link to "
                                     f"{tmp_path / 'moved' / 'run.npz'}, which does not exist; ")


# -- an output that is an input --------------------------------------------------------------------


EXAMPLE = Path(__file__).parents[1] / "examples" / "paper_2dof.toml"


@pytest.mark.parametrize("command, option", [
    ("track", "--write-config"), ("certify", "--out"), ("certify", "--json"),
])
def test_an_output_naming_the_experiment_file_is_refused(tmp_path, capsys, command, option):
    toml = tmp_path / "exp.toml"
    toml.write_text(EXAMPLE.read_text())
    link = tmp_path / ("link.json" if option == "--json" else "link.toml")
    link.symlink_to(toml)
    extra = ["--design"] if option == "--out" else []
    assert main([command, str(toml), *extra, option, str(link)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"boundtrack {command}: error: {option} {link}: is the experiment file this command "
        f"reads ({toml}); give another name, so that the file stays as it is"]
    assert toml.read_text() == EXAMPLE.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["exp.toml", link.name])
