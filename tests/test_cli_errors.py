"""The CLI under bad input: one line per problem on stderr, no traceback, documented exit statuses.

Exit statuses (boundtrack.cli.main): 0 success, 1 a certificate or check did not hold, 2 bad input,
3 a simulation or other run-time failure, 130 interrupted. ``--debug`` shows the traceback.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import types
import warnings
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.cli import main as cli

EXE = shutil.which("boundtrack") or str(Path(sys.executable).with_name("boundtrack"))


def _boundtrack(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run the installed console script, as a user would."""
    return subprocess.run(
        [EXE, *args], capture_output=True, text=True, timeout=120, cwd=cwd, check=False
    )


@pytest.fixture
def boom(monkeypatch):
    """A throw-away subcommand ``boom`` whose action the test sets: the CLI's error mapping is
    checked for every error class without depending on any real command."""
    action: dict[str, object] = {}
    module = types.ModuleType("boundtrack.cli.boom")

    def register(sub):
        p = sub.add_parser("boom")
        p.set_defaults(func=lambda args: action["do"]())  # type: ignore[operator]

    module.register = register  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "boundtrack.cli.boom", module)
    monkeypatch.setitem(cli.COMMANDS, "boom", "boom")
    return action


def _raise(exc: BaseException):
    def do():
        raise exc

    return do


ERRORS = {
    "input": (bt.InputError("q0 must be 2 finite numbers [rad]"), 2),
    "model": (bt.ModelError("arm.urdf: link 'link2' (line 85): mass -2 kg is negative"), 2),
    "gain": (bt.GainError("kp", "proportional gain K_p is -1 N.m; it must be > 0", "joint1"), 2),
    "config": (bt.ConfigError("exp.toml: unknown key 'durration'; valid keys: duration"), 2),
    "trajectory": (bt.TrajectoryError("joint 'joint2' leaves its range at t = 1.2 s"), 2),
    "unknown_name": (bt.UnknownNameError("controller", "pid", ["liu_zhu", "msc"]), 2),
    "check_failed": (bt.CheckFailed("joint 'joint2': bound 25.1 N.m > tau_M = 20 N.m"), 1),
    "simulation": (bt.SimulationError("the run diverged at t = 0.31 s", time=0.31), 3),
    "missing_dependency": (bt.errors.MissingDependencyError("dask", "sweep"), 3),
    "other": (bt.BoundtrackError("something failed"), 3),
}


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_each_error_class_has_its_exit_status(boom, capsys, case):
    exc, status = ERRORS[case]
    boom["do"] = _raise(exc)
    assert cli.main(["boom"]) == status
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [f"boundtrack boom: error: {exc}"]
    assert "Traceback" not in err


def test_one_line_per_problem(boom, capsys):
    boom["do"] = _raise(bt.ModelError("arm.urdf: problem one\narm.urdf: problem two"))
    assert cli.main(["boom"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "boundtrack boom: error: arm.urdf: problem one",
        "boundtrack boom: error: arm.urdf: problem two",
    ]


def test_interrupt_exits_130(boom, capsys):
    boom["do"] = _raise(KeyboardInterrupt())
    assert cli.main(["boom"]) == 130
    assert capsys.readouterr().err.strip() == "boundtrack boom: interrupted"


@pytest.mark.parametrize("case", ["model", "check_failed", "simulation"])
def test_debug_shows_the_traceback(boom, capsys, case):
    """--debug adds the traceback; the exit status still says what failed (an exception left
    to the interpreter would exit 1, which reads as 'a check did not hold')."""
    exc, status = ERRORS[case]
    boom["do"] = _raise(exc)
    assert cli.main(["--debug", "boom"]) == status
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and type(exc).__name__ in err
    assert err.splitlines()[-1] == f"boundtrack boom: error: {exc}"


def test_debug_after_the_command_as_the_error_line_suggests(capsys):
    """'rerun with --debug' is most often done by adding it at the end of the command line."""
    assert cli.main(["track", "--robot", "r2d2", "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "UnknownNameError" in err and "r2d2" in err
    assert cli.main(["track", "--robot", "r2d2"]) == 2  # and without it, one line
    assert "Traceback" not in capsys.readouterr().err


def test_a_command_returning_a_status(boom):
    boom["do"] = lambda: 1
    assert cli.main(["boom"]) == 1


def test_no_command_prints_help_and_exits_2(capsys):
    assert cli.main([]) == 2
    assert "usage: boundtrack" in capsys.readouterr().out


# ----------------------------------------------------------------------------------------------
# Through the installed console script


def test_unknown_subcommand_exit_2():
    proc = _boundtrack("frobnicate")
    assert proc.returncode == 2
    assert "invalid choice: 'frobnicate'" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_unknown_arm_one_line_exit_2():
    proc = _boundtrack("robots", "nope")
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert lines == [lines[0]]
    assert lines[0].startswith("boundtrack robots: error: unknown robot 'nope'")
    assert "known: " in lines[0] and "ur5" in lines[0]


def test_debug_flag_shows_traceback():
    proc = _boundtrack("--debug", "robots", "nope")
    assert proc.returncode == 2  # bad input, as without --debug (not 1: a check that failed)
    assert "Traceback" in proc.stderr and "UnknownNameError" in proc.stderr


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory) -> Path:
    robot = bt.load_robot("direct_drive_2dof")
    gains = bt.Gains.for_robot(robot, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2])
    run = bt.simulate(bt.make_controller("liu_zhu", robot, gains), bt.paper_trajectory(), 0.05)
    return run.save(tmp_path_factory.mktemp("runs") / "run.npz")


def test_missing_and_truncated_run_files(tmp_path, saved_run):
    proc = _boundtrack("view", str(tmp_path / "missing.npz"), "--html", str(tmp_path / "o.html"))
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"boundtrack view: error: {tmp_path / 'missing.npz'}: no such run file"
    ]
    cut = tmp_path / "cut.npz"
    data = saved_run.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    proc = _boundtrack("view", str(cut), "--html", str(tmp_path / "o.html"))
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1 and "not a readable .npz run file" in proc.stderr
    assert not (tmp_path / "o.html").exists()


def test_bad_urdf_one_line_per_problem(tmp_path, saved_run):
    """A URDF with two defects, given to a command: two lines, each naming its element."""
    text = bt.model_path("direct_drive_2dof").read_text()
    text = text.replace('<mass value="2.0"/>', '<mass value="-2"/>').replace(
        'effort="20"', 'effort="-20"'
    )
    bad = tmp_path / "bad.urdf"
    bad.write_text(text)
    proc = _boundtrack("view", str(saved_run), "--robot", str(bad), "--html",
                       str(tmp_path / "o.html"))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 2, lines
    assert any("joint 'joint2'" in x and "effort=-20" in x for x in lines)
    assert any("link 'link2'" in x and "negative" in x for x in lines)
    assert all(x.startswith("boundtrack view: error: ") for x in lines)
    assert "Traceback" not in proc.stderr


def test_load_run_rejects_a_file_that_is_not_a_run(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(
        bt.InputError, match=r"^\S*other.npz: not a boundtrack run \(missing arrays"
    ):
        bt.load_run(path)


# ----------------------------------------------------------------------------------------------
# Divergence: a clear error with the time, and the data up to there


def _paper_controller(robot: bt.Robot) -> bt.TrackingController:
    gains = bt.Gains.for_robot(robot, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2])
    return bt.make_controller("liu_zhu", robot, gains)


def test_impossible_plant_diverges_with_time_and_partial_run(tmp_path):
    """Negative friction (energy pumped in, set by hand past the loader's checks) blows up."""
    robot = bt.load_robot("direct_drive_2dof")
    robot.friction = np.array([-50.0, -5.0])  # [N.m.s/rad]
    with pytest.raises(bt.SimulationError) as info:
        bt.simulate(_paper_controller(robot), bt.paper_trajectory(), 5.0)
    exc = info.value
    assert exc.exit_status == 3
    assert f"t = {exc.time:.6g} s" in str(exc)
    named = re.search(r"joint '(joint\d)' reached ([\d.]+) rad/s \(> max_velocity = 1000 "
                      r"rad/s\)", str(exc))
    assert named and float(named[2]) > 1000.0
    assert 0.0 < exc.time < 5.0
    run = exc.run
    assert run.success is False and run.message == str(exc)
    assert 0 < len(run.t) and run.t[-1] <= exc.time
    assert all(np.isfinite(getattr(run, k)).all() for k in ("q", "v", "e", "xi", "tau"))
    np.testing.assert_allclose(np.diff(run.t), 1e-3)  # the uniform grid, cut at the failure
    # the joint named is the fastest one, as it is in the last sample before the failure
    assert named[1] == run.joint_names[int(np.argmax(np.abs(run.v[-1])))]
    # the partial run saves and loads, marked as failed
    back = bt.load_run(run.save(tmp_path / "diverged.npz"))
    assert back.success is False and "diverged" in back.message
    np.testing.assert_array_equal(back.q, run.q)


def test_speed_limit_is_the_divergence_threshold():
    robot = bt.load_robot("direct_drive_2dof")
    with pytest.raises(
        bt.SimulationError, match=r"joint 'joint\d' reached [\d.]+ rad/s \(> max_velocity = 0.5 "
                                  r"rad/s\)"
    ):
        bt.simulate(_paper_controller(robot), bt.paper_trajectory(), 1.0, max_velocity=0.5)


class _BrokenTrajectory(bt.Trajectory):
    """The paper's trajectory, NaN from ``t_bad`` [s] on (a user's own Trajectory gone wrong)."""

    dof = 2

    def __init__(self, t_bad: float) -> None:
        self.t_bad = t_bad
        self.base = bt.paper_trajectory()

    def evaluate(self, t):
        q, qd, qdd = self.base.evaluate(t)
        return (q * np.nan if t >= self.t_bad else q), qd, qdd

    def describe(self):
        return {"type": "broken", "t_bad": self.t_bad}


def test_non_finite_trajectory_mid_run():
    robot = bt.load_robot("direct_drive_2dof")
    with pytest.raises(bt.SimulationError, match="desired trajectory is not finite there") as info:
        bt.simulate(_paper_controller(robot), _BrokenTrajectory(0.1), 1.0)
    assert 0.1 <= info.value.time < 0.2
    assert info.value.run.t[-1] < 0.1 + 1e-9


def test_non_finite_trajectory_at_start_is_bad_input():
    robot = bt.load_robot("direct_drive_2dof")
    with pytest.raises(bt.TrajectoryError, match="not finite at t = 0 s") as info:
        bt.simulate(_paper_controller(robot), _BrokenTrajectory(0.0), 1.0)
    assert info.value.exit_status == 2


def test_step_budget_exhausted():
    robot = bt.load_robot("direct_drive_2dof")
    with pytest.raises(bt.SimulationError,
                       match="more than 50 integrator steps before t = ") as info:
        bt.simulate(_paper_controller(robot), bt.paper_trajectory(), 1.0, max_steps=50)
    assert "too stiff to integrate" in str(info.value) and 'mode = "sampled"' in str(info.value)


def test_the_integrators_own_warning_is_in_the_error_not_on_stderr():
    """Viscous friction of 1e300 (past the loader's checks) makes LSODA fail at once: scipy's
    warning, which says why, was printed as two lines of its source; it is in the error."""
    robot = bt.load_robot("direct_drive_2dof", friction=1e300)
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        with pytest.raises(bt.SimulationError, match="integrator failed at t = 0 s") as info:
            bt.simulate(_paper_controller(robot), bt.paper_trajectory(), 1.0)
    assert "Repeated convergence failures" in str(info.value)
    assert not [w for w in said if "scipy" in w.filename], [str(w.message) for w in said]


def test_a_laws_own_warning_still_reaches_the_user_once():
    """The stepped driver turns the integrator's warnings into its errors, not a user's law's
    own: the run goes on and the warning reaches the user as Python shows it, not once per
    step (Python shows it again after any change of the warning filters, as the driver's)."""

    class Noisy(bt.TrackingController):
        def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
            warnings.warn("my law's own warning", UserWarning, stacklevel=1)
            return super().torque(q, e, xi, qd_dot, qd_ddot)

    robot = bt.load_robot("direct_drive_2dof")
    ctrl = Noisy(robot, _paper_controller(robot).gains, "atan")
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("default")
        run = bt.simulate(ctrl, bt.paper_trajectory(), 0.05, method="RK45")  # stepped
    mine = [w for w in said if str(w.message) == "my law's own warning"]
    assert run.success and run.metadata["integrator_steps"] > 10
    assert 1 <= len(mine) <= 3


# ----------------------------------------------------------------------------------------------
# Nothing half-written


def test_interrupted_write_leaves_nothing(tmp_path):
    from boundtrack._io import atomic_path

    target = tmp_path / "out" / "table.csv"
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_path(target) as tmp:
            tmp.write_text("half a ta")
            raise RuntimeError("disk full")
    assert not target.exists()
    assert list(target.parent.iterdir()) == []  # no temporary file behind


def test_interrupted_overwrite_keeps_the_old_file(tmp_path):
    from boundtrack._io import atomic_path, write_text_atomic

    target = write_text_atomic(tmp_path / "summary.md", "the complete old file\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("the new fi")
            raise KeyboardInterrupt
    assert target.read_text() == "the complete old file\n"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.md"]


def test_interrupted_run_save(tmp_path, monkeypatch, saved_run):
    """Run.save failing inside numpy (half the archive written) leaves the old run intact."""
    run = bt.load_run(saved_run)
    target = tmp_path / "run.npz"
    run.save(target)
    before = target.read_bytes()

    def half_then_fail(fh, **arrays):
        fh.write(before[: len(before) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", half_then_fail)
    with pytest.raises(OSError, match="No space left"):
        run.save(target)
    assert target.read_bytes() == before
    with pytest.raises(OSError, match="No space left"):
        run.save(tmp_path / "fresh.npz")  # a first save, interrupted: no file at all
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]
    np.testing.assert_array_equal(bt.load_run(target).tau, run.tau)


def test_killed_writer_leaves_no_file_under_the_final_name(tmp_path):
    """SIGKILL in the middle of a write (no clean-up can run): the target name never appears."""
    target = tmp_path / "big.npz"
    code = (
        "import sys, time\n"
        "from boundtrack._io import atomic_path\n"
        f"with atomic_path({str(target)!r}) as tmp:\n"
        "    with open(tmp, 'wb') as fh:\n"
        "        fh.write(b'x' * 1_000_000); fh.flush()\n"
        "        print('writing', flush=True); time.sleep(60)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"  # type: ignore[union-attr]
        proc.kill()
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not target.exists()
    with pytest.raises(bt.InputError, match="no such run file"):
        bt.load_run(target)
    # what is left is a hidden temporary file, never something that loads as the target
    leftovers = list(tmp_path.iterdir())
    assert all(p.name.startswith(".big.npz.") for p in leftovers)


# ----------------------------------------------------------------------------------------------
# track and certify: the statuses a user sees

_EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _toml(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_certify_pass_and_fail(tmp_path, capsys):
    assert cli.main(["certify", str(_EXAMPLES / "paper_2dof.toml")]) == 0
    capsys.readouterr()
    text = (_EXAMPLES / "paper_2dof.toml").read_text()
    text = text.replace("kp = [4.5, 4.0]", "kp = [45.0, 40.0]").replace(
        "kd = [1.5, 0.5]", "kd = [15.0, 5.0]"
    )
    assert "kp = [45.0, 40.0]" in text
    assert cli.main(["certify", str(_toml(tmp_path, text))]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("boundtrack certify: error: ") and "joint" in err[0]


def test_track_bad_experiment_key(tmp_path, capsys):
    text = (_EXAMPLES / "paper_2dof.toml").read_text().replace("duration =", "durration =")
    assert cli.main(["track", str(_toml(tmp_path, text)), "--no-progress"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "unknown key 'durration'" in err[0] and "valid keys:" in err[0]


def test_track_divergence_exits_3_and_keeps_the_data(tmp_path, capsys):
    """The linear controller with huge gains sampled at 100 Hz is unstable: exit 3, and the run
    up to the failure is saved (success = False)."""
    path = _toml(
        tmp_path,
        'duration = 2.0\ncontroller = "loria_ortega"\nmode = "sampled"\n'
        '[robot]\nname = "direct_drive_2dof"\n[trajectory]\ntype = "paper"\n'
        "[gains]\nkp = [20000.0, 20000.0]\nkd = [2000.0, 2000.0]\n[sampled]\nrate = 100.0\n",
    )
    out = tmp_path / "diverged.npz"
    assert cli.main(["track", str(path), "--out", str(out), "--no-progress"]) == 3
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert len(err) == 1 and "diverged at t = " in err[0]
    run = bt.load_run(out)
    assert run.success is False and "diverged" in run.message
    assert 0 < run.t[-1] < 2.0 and np.isfinite(run.q).all()
    assert f"saved to {out}" in captured.out


def test_a_diverged_run_of_uncertified_gains_says_so_and_what_designs_some(tmp_path, capsys):
    """The bounded law with K_p = 4.5e12 N.m on joint 1 throws the arm in the first period; its
    torque bound is at least K_p times the arctangent saturation's bound pi/2, far above tau_M =
    120 N.m: the message names the joint, the bound and the command that designs certified
    gains."""
    text = (_EXAMPLES / "paper_2dof.toml").read_text()
    text = re.sub(r"(?m)^kp = .*$", "kp = [4.5e12, 4.0]", text)
    text = re.sub(r"(?m)^mode = .*$", 'mode = "sampled"', text).replace("duration = 10.0",
                                                                         "duration = 0.2")
    path = _toml(tmp_path, text)
    report = tmp_path / "r.json"
    assert cli.main(["track", str(path), "--out", str(tmp_path / "r.npz"), "--no-progress",
                     "--json", str(report)]) == 3
    err = capsys.readouterr().err.splitlines()
    # --json says the run failed, with the same error, and lists the run kept up to it
    data = json.loads(report.read_text())
    assert data["success"] is False and err[0] == f"boundtrack track: error: {data['error']}"
    assert data["files"] == [str(tmp_path / "r.npz")] and 0.0 < data["failed_at_s"] < 0.2
    named = re.search(r"diverged at t = .*; the gains are not certified: on joint 'joint1' the "
                      r"torque bound of Eq. \(16\) is ([\d.e+]+) N.m, above its limit tau_M = "
                      r"120 N.m; boundtrack certify (\S+) --design proposes certified gains$",
                      err[0])
    assert len(err) == 1 and named, err
    assert float(named[1]) >= 4.5e12 * np.pi / 2 and named[2] == str(path)
    # the run kept records the bound as a finished run does (its torque figure says it)
    kept = bt.load_run(tmp_path / "r.npz")
    assert not kept.success
    assert kept.metadata["certified_bound"][0] == pytest.approx(float(named[1]), rel=1e-3)


def test_a_run_of_uncertified_gains_that_stays_inside_warns_and_says_what_designs_some(
        tmp_path, capsys):
    """From the trajectory's start (zero error) the bounded law with K_p = 4.5e6 N.m on joint 1
    tracks with the feedforward alone, well inside tau_M: the run succeeds (exit 0), but its
    gains are not certified (Eq. (16) is at least K_p pi/2 there), so one warning says so, names
    the joint and the command, and --json records ``certified`` false. The paper's own gains:
    no warning, ``certified`` true."""
    text = (_EXAMPLES / "paper_2dof.toml").read_text().replace("duration = 10.0",
                                                               "duration = 0.5")
    good = _toml(tmp_path, text, "good.toml")
    text = re.sub(r"(?m)^kp = .*$", "kp = [4.5e6, 4.0]", text)
    text = re.sub(r"(?ms)^\[initial\].*", "", text)  # q0 = q_d(0): no error to correct
    bad = _toml(tmp_path, text, "bad.toml")
    for path, certified in ((good, True), (bad, False)):
        report = tmp_path / f"{path.stem}.json"
        assert cli.main(["track", str(path), "--out", str(tmp_path / f"{path.stem}.npz"),
                         "--no-progress", "--json", str(report)]) == 0
        err = capsys.readouterr().err.splitlines()
        assert json.loads(report.read_text())["certified"] is certified
        if certified:
            assert not [line for line in err if "certified" in line], err
            continue
        named = re.fullmatch(
            r"warning: the gains are not certified: on joint 'joint1' the torque bound of Eq. "
            r"\(16\) is ([\d.e+]+) N.m, above its limit tau_M = 120 N.m; this run's torque "
            r"stayed inside, but nothing guarantees it from another initial error; boundtrack "
            r"certify (\S+) --design proposes certified gains", err[-1])
        assert named, err
        assert float(named[1]) >= 4.5e6 * np.pi / 2 and named[2] == str(path)


def test_a_reader_that_goes_away_ends_the_command_silently() -> None:
    """``boundtrack certify ... | head -1``: no error message, no traceback, status 141."""
    exe = Path(sys.executable).with_name("boundtrack")
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line
    proc = subprocess.run([str(exe), "certify", "--robot", "direct_drive_2dof"], stdout=write,
                          stderr=subprocess.PIPE, text=True, check=False)
    os.close(write)
    assert proc.returncode == 141 and proc.stderr == "", proc.stderr


@pytest.mark.parametrize("command", sorted(__import__("boundtrack.cli.args",
                                                       fromlist=["EPILOGS"]).EPILOGS))
def test_help_ends_with_examples_that_parse_and_the_exit_statuses(command, capsys) -> None:
    import shlex

    from boundtrack.cli.args import EPILOGS

    with pytest.raises(SystemExit) as stop:
        cli.main([command, "--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    tail = text[text.index("examples:"):]
    examples, statuses = EPILOGS[command]
    assert len(examples) >= 2 and "exit status:" in tail
    for line in examples + statuses:
        assert f"  {line}\n" in tail
    parser = cli.build_parser()
    for example in examples:
        words = shlex.split(example)
        assert words[:2] == ["boundtrack", command]
        assert parser.parse_args(words[1:]).command == command  # every option exists


def test_robots_json_gives_every_limit_with_its_unit(capsys) -> None:
    import json

    assert cli.main(["robots", "--json"]) == 0
    arms = json.loads(capsys.readouterr().out)
    two = next(a for a in arms if a["name"] == "direct_drive_2dof")
    assert [j["effort_limit"] for j in two["joints"]] == [120.0, 20.0]  # the URDF's
    assert {j["effort_unit"] for j in two["joints"]} == {"N.m"}
    assert [j["friction"] for j in two["joints"]] == [2.5, 0.2]
    assert cli.main(["robots", "ur5", "--json"]) == 0
    ur5 = json.loads(capsys.readouterr().out)
    assert ur5["dof"] == 6 and ur5["urdf"].endswith(".urdf")


def test_quiet_prints_nothing_on_stdout(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run.npz"
    assert cli.main(["track", "--robot", "direct_drive_2dof", "--duration", "0.2", "--out",
                     str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and out.exists()
    assert "did not converge" in captured.err  # warnings stay
    assert cli.main(["certify", "--robot", "direct_drive_2dof", "-q"]) == 0
    assert capsys.readouterr().out == ""


def test_install_hint_works_from_an_index_and_from_a_checkout() -> None:
    text = str(bt.errors.MissingDependencyError("dask", "sweep"))
    assert "pip install 'boundtrack[sweep]' (from a package index)" in text
    assert "pip install '.[sweep]' (in a checkout of boundtrack)" in text


@pytest.mark.parametrize("command", ["view", "plot"])
def test_an_empty_run_file_is_said_to_be_empty(tmp_path, capsys, command):
    empty = tmp_path / "empty.npz"
    empty.touch()
    out = ["--html", str(tmp_path / "v.html")] if command == "view" else [
        "--out", str(tmp_path / "figs")]
    assert cli.main([command, str(empty), *out]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines == [f"boundtrack {command}: error: {empty}: the file is empty (0 bytes), not a "
                     "run saved by boundtrack; runs are the .npz files that boundtrack track "
                     "writes (--out RUN.npz), as do boundtrack reproduce (runs/<controller>.npz) "
                     "and Run.save"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.npz"]
