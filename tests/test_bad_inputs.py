"""Every command over a corpus of bad inputs: one line in boundtrack's words, no traceback, exit
2 (bad input) or 3 (run-time failure), a message naming the key, file, joint or value at fault,
and nothing created or changed where the command writes (the working folder, compared before
and after). The commands run in this process (``boundtrack.cli.main.main``), with short runs."""

from __future__ import annotations

import errno
import os
import re
import shutil
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.cli.main import main
from boundtrack.sweep import load_sweep, run_sweep

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "models" / "direct_drive_2dof.urdf"

EXPERIMENT = """\
duration = 0.2
controller = "liu_zhu"
mode = "sampled"

[robot]
name = "direct_drive_2dof"

[trajectory]
type = "paper"

[gains]
kp = [4.5, 4.0]
kd = [1.5, 0.5]

[initial]
q0 = "start"

[sampled]
rate = 1000.0
substeps = 1
"""

SWEEP = """\
[sweep]
name = "corpus"
samples = 2
seed = 3
batch_size = 2

[setup]
duration = 0.1

[setup.robot]
name = "direct_drive_2dof"

[base]
kp = [4.5, 4.0]
kd = [1.5, 0.5]

[grid]
controller = ["liu_zhu", "msc"]

[random]
mass_error = { uniform = [-0.2, 0.2] }
"""


def edited(text: str, *changes: tuple[str, str]) -> str:
    """``text`` with each (old, new) replaced once; every old must be there."""
    for old, new in changes:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def exp(*changes: tuple[str, str]) -> str:
    return edited(EXPERIMENT, *changes)


def sweep(*changes: tuple[str, str]) -> str:
    return edited(SWEEP, *changes)


@dataclass
class Case:
    """A command line (``{tmp}`` is the working folder), the files it reads, the exit status
    and the words the message must hold; ``setup`` prepares anything else."""

    argv: list[str]
    status: int
    needles: tuple[str, ...]
    files: dict[str, str | bytes] = field(default_factory=dict)
    setup: Callable[[Path, pytest.MonkeyPatch], None] | None = None


def _run_file(folder: Path, name: str = "run.npz", urdf: Path = URDF) -> Path:
    robot = bt.load_robot(urdf)
    gains = bt.Gains.for_robot(robot, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=1.0, kxi=1.0, u=500.0)
    run = bt.simulate_sampled(bt.make_controller("liu_zhu", robot, gains),
                              bt.paper_trajectory(), 0.05, rate=1000.0)
    return run.save(folder / name)


def _runs(tmp: Path, mp: pytest.MonkeyPatch) -> None:
    """Run files for ``view`` and ``plot``: a good one, one cut in half, one that is no run,
    one whose metadata is a list, and one whose URDF has gone."""
    good = _run_file(tmp)
    data = good.read_bytes()
    (tmp / "cut.npz").write_bytes(data[: len(data) // 2])
    np.savez(tmp / "other.npz", x=np.zeros(3))
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(tmp / "listmeta.npz", "w") as dst:
        for info in src.infolist():
            body = src.read(info)
            if info.filename == "metadata.npy":
                buf = tmp / "m.npy"
                np.save(buf, np.array("[1, 2]"))
                body = buf.read_bytes()
                buf.unlink()
            dst.writestr(info.filename, body)
    own = tmp / "own" / "arm.urdf"
    own.parent.mkdir()
    own.write_text(URDF.read_text().replace('<mass value="2.0"/>', '<mass value="3.0"/>'))
    _run_file(tmp, "lost.npz", own)
    shutil.rmtree(own.parent)


def _unreadable(tmp: Path, mp: pytest.MonkeyPatch) -> None:
    """exp.toml cannot be read (as root, chmod 000 does not stop reading: the read fails)."""
    real = Path.read_text

    def read_text(self: Path, *args: object, **kwargs: object) -> str:
        if self.name == "exp.toml":
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
        return real(self, *args, **kwargs)  # type: ignore[arg-type]

    mp.setattr(Path, "read_text", read_text)


def _disk_full(tmp: Path, mp: pytest.MonkeyPatch) -> None:
    from boundtrack.sim.run import Run

    real = Run.save

    def save(self: Run, path: str | os.PathLike[str]) -> Path:
        if Path(path).resolve().parent == tmp.resolve():
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(self, path)

    mp.setattr(Run, "save", save)


def _swept(tmp: Path, mp: pytest.MonkeyPatch) -> None:
    """A finished sweep in out/ of arm.urdf, whose link2 mass is then edited."""
    (tmp / "arm.urdf").write_text(URDF.read_text())
    run_sweep(load_sweep(tmp / "sweep.toml"), tmp / "out", workers=0, progress=False,
              report=False)
    (tmp / "arm.urdf").write_text(URDF.read_text().replace('<mass value="2.0"/>',
                                                           '<mass value="2.5"/>'))


def _fast_sinusoid() -> str:
    return exp(('[trajectory]\ntype = "paper"',
                '[trajectory]\ntype = "sinusoid"\ncenter = [0.0, 0.0]\n'
                'amplitude = [0.1, 0.1]\nomega = [6283.0, 1.0]'))


RAMPED = ('type = "ramped_sinusoid"\noffset = [0.0, 0.0]\nramp = [0.0, 0.0]\n'
          'amplitude = [0.3, 0.3]\nomega = {omega}\nrate = {rate}')
TRACK = ["track", "{tmp}/exp.toml", "--no-progress", "--out", "{tmp}/out/run.npz"]
NESTED = "duration = " + "[" * 100_000 + "]" * 100_000 + "\n"

CASES: dict[str, Case] = {
    # -- experiment files through track ----------------------------------------------------------
    "controller_a_list": Case(TRACK, 2, ("controller", "['liu_zhu']"),
                              {"exp.toml": exp(('controller = "liu_zhu"',
                                                'controller = ["liu_zhu"]'))}),
    "trajectory_type_a_list": Case(TRACK, 2, ("[trajectory]", "type", "['paper']"),
                                   {"exp.toml": exp(('type = "paper"', 'type = ["paper"]'))}),
    "nested_1e5_deep": Case(TRACK, 2, ("exp.toml", "nested too deeply"),
                            {"exp.toml": NESTED + exp(("duration = 0.2\n", ""))}),
    "duration_1e9": Case(TRACK, 2, ("duration", "1e+09"),
                         {"exp.toml": exp(("duration = 0.2", "duration = 1e9"))}),
    "duration_1e308": Case(TRACK, 2, ("duration", "1e+308", "shorten the duration"),
                           {"exp.toml": exp(("duration = 0.2", "duration = 1e308"))}),
    "certify_duration_1e308": Case(["certify", "{tmp}/exp.toml"], 2,
                                   ("duration", "1e+308", "shorten the duration"),
                                   {"exp.toml": exp(("duration = 0.2", "duration = 1e308"))}),
    "sampled_rate_1e9": Case(TRACK, 2, ("rate", "1e+09"),
                             {"exp.toml": exp(("rate = 1000.0", "rate = 1e9"))}),
    "output_rate_1e9": Case(TRACK, 2, ("output", "1e+09"),
                            {"exp.toml": exp(('mode = "sampled"',
                                              'mode = "continuous"\noutput_rate = 1e9'))}),
    "output_rate_1e-9": Case(TRACK, 2, ("output", "1e-09"),
                             {"exp.toml": exp(('mode = "sampled"',
                                               'mode = "continuous"\noutput_rate = 1e-9'))}),
    "unreadable_file": Case(TRACK, 2, ("exp.toml", "cannot be read", "Permission denied"),
                            {"exp.toml": EXPERIMENT}, _unreadable),
    "q0_true": Case(TRACK, 2, ("[initial] q0", "true/false are not numbers"),
                    {"exp.toml": exp(('q0 = "start"', "q0 = true"))}),
    "substeps_1e7": Case(TRACK, 2, ("[sampled] substeps", "<= 1000", "10000000"),
                         {"exp.toml": exp(("substeps = 1", "substeps = 10000000"))}),
    "sinusoid_at_1_khz": Case(TRACK, 2, ("joint1", "velocity limit"),
                              {"exp.toml": _fast_sinusoid()}),
    "ramped_rate_1e308": Case(TRACK, 2, ("joint 'joint1'", "not finite", "check its parameters"),
                              {"exp.toml": exp(('type = "paper"', RAMPED.format(
                                  omega="[0.8, 1.2]", rate="[1e308, 2.0]")))}),
    "certify_ramped_omega_1e308": Case(["certify", "{tmp}/exp.toml"], 2,
                                       ("joint 'joint1'", "not finite", "check its parameters"),
                                       {"exp.toml": exp(('type = "paper"', RAMPED.format(
                                           omega="[1e308, 1.2]", rate="[2.0, 2.0]")))}),
    "kp_negative": Case(TRACK, 2, ("kp", "joint1", "-4.5"),
                        {"exp.toml": exp(("kp = [4.5, 4.0]", "kp = [-4.5, 4.0]"))}),
    "kp_nan": Case(TRACK, 2, ("kp", "joint2", "nan"),
                   {"exp.toml": exp(("kp = [4.5, 4.0]", "kp = [4.5, nan]"))}),
    "kp_three_values": Case(TRACK, 2, ("kp", "3 values", "joint1, joint2"),
                            {"exp.toml": exp(("kp = [4.5, 4.0]", "kp = [4.5, 4.0, 1.0]"))}),
    "kp_text": Case(TRACK, 2, ("kp", "'strong'"),
                    {"exp.toml": exp(("kp = [4.5, 4.0]", 'kp = "strong"'))}),
    "ke_below_1": Case(TRACK, 2, ("ke", "0.5", ">= 1"),
                       {"exp.toml": exp(("kd = [1.5, 0.5]", "kd = [1.5, 0.5]\nke = 0.5"))}),
    "misspelt_key": Case(TRACK, 2, ("'durration'", "did you mean 'duration'"),
                         {"exp.toml": exp(("duration = 0.2", "durration = 0.2"))}),
    "misspelt_gain": Case(TRACK, 2, ("'Kp'", "[gains]"),
                          {"exp.toml": exp(("kp = [4.5, 4.0]", "Kp = [4.5, 4.0]"))}),
    "unknown_robot": Case(TRACK, 2, ("'r2d2'",),
                          {"exp.toml": exp(('name = "direct_drive_2dof"', 'name = "r2d2"'))}),
    "missing_urdf": Case(TRACK, 2, ("missing.urdf",),
                         {"exp.toml": exp(('name = "direct_drive_2dof"',
                                           'path = "missing.urdf"'))}),
    "robot_name_empty": Case(TRACK, 2, ("[robot] name must be a robot name", "(empty)"),
                             {"exp.toml": exp(('name = "direct_drive_2dof"', 'name = ""'))}),
    "robot_name_and_path": Case(TRACK, 2, ("[robot]", "name", "path"),
                                {"exp.toml": exp(('name = "direct_drive_2dof"',
                                                  'name = "ur5"\npath = "arm.urdf"'))}),
    "bad_urdf_mass": Case(TRACK, 2, ("bad.urdf", "link 'link2'", "mass -2 kg"),
                          {"exp.toml": exp(('name = "direct_drive_2dof"', 'path = "bad.urdf"')),
                           "bad.urdf": URDF.read_text().replace('<mass value="2.0"/>',
                                                                '<mass value="-2"/>')}),
    "unknown_controller": Case(TRACK, 2, ("'pid'", "liu_zhu"),
                               {"exp.toml": exp(('controller = "liu_zhu"',
                                                 'controller = "pid"'))}),
    "misspelt_controller": Case(TRACK, 2, ("controller 'liuzhu'", "did you mean 'liu_zhu'?"),
                                {"exp.toml": exp(('controller = "liu_zhu"',
                                                  'controller = "liuzhu"'))}),
    "misspelt_trajectory_type": Case(TRACK, 2, ("[trajectory] type 'papr'",
                                                "did you mean 'paper'?"),
                                     {"exp.toml": exp(('type = "paper"', 'type = "papr"'))}),
    "misspelt_filter": Case(TRACK, 2, ("[initial] filter 'stedy'", "did you mean 'steady'?"),
                            {"exp.toml": exp(('q0 = "start"',
                                              'q0 = "start"\nfilter = "stedy"'))}),
    "unknown_mode": Case(TRACK, 2, ("'fast'",),
                         {"exp.toml": exp(('mode = "sampled"', 'mode = "fast"'))}),
    "clip_text": Case(TRACK, 2, ("clip", "'yes'"),
                      {"exp.toml": exp(('mode = "sampled"', 'mode = "sampled"\nclip = "yes"'))}),
    "q0_degrees": Case(TRACK, 2, ("[initial] q0", "joint1", "90 rad", "radians, not degrees"),
                       {"exp.toml": exp(('q0 = "start"', "q0 = [90, 45]"))}),
    # a ragged list was an unexpected ValueError, a list of one-element lists ran as if flat
    "q0_ragged_list_of_lists": Case(TRACK, 2, ("[initial] q0", "[[0.0], 0.0]", "list of lists"),
                                    {"exp.toml": exp(('q0 = "start"', "q0 = [[0.0], 0.0]"))}),
    "kp_list_of_lists": Case(TRACK, 2, ("gain kp", "list of lists", "a list of 2"),
                             {"exp.toml": exp(("kp = [4.5, 4.0]", "kp = [[4.5], [4.0]]"))}),
    "v0_nan": Case(TRACK, 2, ("[initial] v0", "joint1", "nan"),
                   {"exp.toml": exp(('q0 = "start"', 'q0 = "start"\nv0 = [nan, 0.0]'))}),
    "v0_beyond_the_velocity_limit": Case(TRACK, 2, ("[initial] v0", "joint1", "1e+308 rad/s",
                                                    "velocity limit 10 rad/s"),
                                         {"exp.toml": exp(('q0 = "start"',
                                                           'q0 = "start"\nv0 = [1e308, 0.0]'))}),
    "filter_unknown": Case(TRACK, 2, ("[initial] filter", "'warm'"),
                           {"exp.toml": exp(('q0 = "start"', 'q0 = "start"\nfilter = "warm"'))}),
    "margin_one": Case(TRACK, 2, ("[certify] margin", "1.0"),
                       {"exp.toml": EXPERIMENT + "\n[certify]\nmargin = 1.0\n"}),
    "spline_csv_missing": Case(TRACK, 2, ("nope.csv",),
                               {"exp.toml": exp(('type = "paper"',
                                                 'type = "spline"\ncsv = "nope.csv"'))}),
    "spline_csv_a_folder": Case(TRACK, 2, ("wp.csv: is a folder", "CSV file of waypoints"),
                                {"exp.toml": exp(('type = "paper"',
                                                  'type = "spline"\ncsv = "wp.csv"'))},
                                lambda tmp, mp: (tmp / "wp.csv").mkdir()),
    "spline_csv_text": Case(TRACK, 2, ("wp.csv", "line 3", "'abc'"),
                            {"exp.toml": exp(('type = "paper"', 'type = "spline"\ncsv = "wp.csv"')),
                             "wp.csv": "t,joint1,joint2\n0,0,0\n1,abc,0.1\n2,0,0\n"}),
    "spline_csv_a_number": Case(TRACK, 2, ("exp.toml", "[trajectory] csv", "in quotes", "got 5"),
                                {"exp.toml": exp(('type = "paper"',
                                                  'type = "spline"\ncsv = 5'))}),
    "spline_csv_time_1e308": Case(TRACK, 2, ("wp.csv", "no spline can be computed",
                                             "1e+308 s"),
                                  {"exp.toml": exp(('type = "paper"',
                                                    'type = "spline"\ncsv = "wp.csv"')),
                                   "wp.csv": "t,joint1,joint2\n0,0,0\n1e308,0.1,0.1\n"}),
    "spline_csv_value_1e308": Case(TRACK, 2, ("wp.csv", "no spline can be computed",
                                              "values up to 1e+308"),
                                   {"exp.toml": exp(('type = "paper"',
                                                     'type = "spline"\ncsv = "wp.csv"')),
                                    "wp.csv": "t,joint1,joint2\n0,0,0\n1,1e308,0\n2,0,0\n"}),
    "lock_unknown_joint": Case(TRACK, 2, ("'elbow'", "joint1, joint2"),
                               {"exp.toml": exp(('name = "direct_drive_2dof"',
                                                 'name = "direct_drive_2dof"\n'
                                                 'locked_joints = { elbow = 0.0 }'))}),
    "locked_joint_text": Case(TRACK, 2, ("locked joint 'joint1'", "'x'", "locked_joints"),
                              {"exp.toml": exp(('name = "direct_drive_2dof"',
                                                'name = "direct_drive_2dof"\n'
                                                'locked_joints = { joint1 = "x" }'))}),
    "locked_joint_true": Case(TRACK, 2, ("locked joint 'joint1'", "must be a number", "True"),
                              {"exp.toml": exp(('name = "direct_drive_2dof"',
                                                'name = "direct_drive_2dof"\n'
                                                'locked_joints = { joint1 = true }'))}),
    "lock_option_nan": Case(["track", "--robot", "direct_drive_2dof", "--lock", "joint1=nan",
                             "--out", "{tmp}/out/run.npz"], 2,
                            ("locked joint 'joint1'", "finite number", "nan", "--lock")),
    "lock_every_joint": Case(["track", "--robot", "direct_drive_2dof", "--lock",
                              "joint1=0,joint2=0", "--out", "{tmp}/out/run.npz"], 2,
                             ("every joint is held (joint1, joint2)", "leave at least one")),
    "effort_negative": Case(TRACK, 2, ("effort limit", "joint1", "-1"),
                            {"exp.toml": exp(('name = "direct_drive_2dof"',
                                              'name = "direct_drive_2dof"\n'
                                              'effort_limit = [-1.0, 20.0]'))}),
    "friction_three_values": Case(TRACK, 2, ("friction", "3 values"),
                                  {"exp.toml": exp(('name = "direct_drive_2dof"',
                                                    'name = "direct_drive_2dof"\n'
                                                    'friction = [0.1, 0.1, 0.1]'))}),
    "gains_not_a_table": Case(TRACK, 2, ("gains", "table"),
                              {"exp.toml": "gains = 5\n" + exp(
                                  ("[gains]\nkp = [4.5, 4.0]\nkd = [1.5, 0.5]\n", ""))}),
    "broken_toml": Case(TRACK, 2, ("exp.toml", "not valid TOML", "line 1"),
                        {"exp.toml": "duration = = 3\n"}),
    # a Latin-1 byte in a comment (an editor's "Western" encoding): the line, as TOML errors say
    "latin1_comment": Case(TRACK, 2, ("exp.toml", "not a UTF-8 text file", "byte 0xe9",
                                      "at line 2, column 12)"),
                           {"exp.toml": exp(("duration = 0.2\n",
                                             "duration = 0.2\n# 10 s, caf\u00e9 test\n"
                                             )).encode("latin-1")}),
    "not_utf8": Case(TRACK, 2, ("exp.toml", "not a UTF-8 text file"),
                     {"exp.toml": b"\xff\xfe\x00binary"}),
    "duration_zero": Case(TRACK, 2, ("duration", "0"),
                          {"exp.toml": exp(("duration = 0.2", "duration = 0"))}),
    "duration_true": Case(TRACK, 2, ("duration", "True"),
                          {"exp.toml": exp(("duration = 0.2", "duration = true"))}),
    "experiment_a_folder": Case(TRACK, 2, ("exp.toml: is a folder", "experiment file (.toml)"),
                                setup=lambda tmp, mp: (tmp / "exp.toml").mkdir()),
    "experiment_a_urdf": Case(["track", str(URDF), "--out", "{tmp}/out/run.npz"], 2,
                              ("not valid TOML", "is a URDF", f"--robot {URDF}")),
    "experiment_a_run": Case(["track", "{tmp}/run.npz", "--out", "{tmp}/out/run.npz"], 2,
                             ("run.npz", "not a UTF-8 text file", "boundtrack plot"),
                             setup=_runs),
    "no_such_experiment": Case(TRACK, 2, ("exp.toml", "no such experiment file"), {}),
    # -- track's options --------------------------------------------------------------------------
    "duration_1e-300": Case(TRACK + ["--duration", "1e-300"], 2, ("1e-300",),
                            {"exp.toml": EXPERIMENT}),
    "rate_1e-300": Case(TRACK + ["--rate", "1e-300"], 2, ("1e-300",), {"exp.toml": EXPERIMENT}),
    "duration_nan": Case(TRACK + ["--duration", "nan"], 2, ("--duration", "nan"),
                         {"exp.toml": EXPERIMENT}),
    "duration_negative": Case(TRACK + ["--duration", "-1"], 2, ("--duration", "-1"),
                              {"exp.toml": EXPERIMENT}),
    "rate_with_continuous_mode": Case(TRACK + ["--mode", "continuous", "--rate", "50"], 2,
                                      ("--rate", "continuous-time (--mode continuous)",
                                       "output_rate"), {"exp.toml": EXPERIMENT}),
    "plot_figure_of_track_a_folder": Case(TRACK + ["--plot"], 2,
                                          ("--plot (next to the run file)",
                                           "out/run_torque.png", "is a folder"),
                                          {"exp.toml": EXPERIMENT},
                                          lambda tmp, mp: (tmp / "out" / "run_torque.png").mkdir(
                                              parents=True)),
    "out_a_folder": Case(["track", "{tmp}/exp.toml", "--out", "{tmp}/out.npz"], 2,
                         ("--out", "out.npz", "is a folder"), {"exp.toml": EXPERIMENT},
                         lambda tmp, mp: (tmp / "out.npz").mkdir()),
    "out_under_a_file": Case(["track", "{tmp}/exp.toml", "--out", "{tmp}/exp.toml/run.npz"], 2,
                             ("--out", "exp.toml is a file, not a folder"),
                             {"exp.toml": EXPERIMENT}),
    "out_suffix": Case(["track", "{tmp}/exp.toml", "--out", "{tmp}/run.txt"], 2,
                       ("--out", "run.txt", "ending in .npz"), {"exp.toml": EXPERIMENT}),
    "write_config_dev_null": Case(TRACK + ["--write-config", "/dev/null"], 2,
                                  ("--write-config", "/dev/null", ".toml"),
                                  {"exp.toml": EXPERIMENT}),
    "write_config_link_to_dev_null": Case(TRACK + ["--write-config", "{tmp}/null.toml"], 2,
                                          ("--write-config", "/dev/null (the target of the link "
                                           "null.toml): is a character device"),
                                          {"exp.toml": EXPERIMENT},
                                          lambda tmp, mp: (tmp / "null.toml").symlink_to(
                                              "/dev/null")),
    "effort_limit_option_text": Case(["track", "--robot", "direct_drive_2dof", "--effort-limit",
                                      "big"], 2, ("--effort-limit", "'big'")),
    "effort_limit_unknown_joint": Case(["track", "--robot", "direct_drive_2dof",
                                        "--effort-limit", "elbow=5", "--out",
                                        "{tmp}/out/run.npz"], 2, ("elbow",)),
    "lock_option_text": Case(["track", "--robot", "direct_drive_2dof", "--lock", "joint1=abc"], 2,
                             ("--lock", "'joint1=abc'", "joint=value pairs [rad or m]",
                              "wrist_3_joint=0")),
    "lock_option_twice": Case(["track", "--robot", "direct_drive_2dof", "--lock",
                               "joint1=0,joint1=1"], 2, ("--lock", "joint 'joint1' twice")),
    "lock_option_no_name": Case(["track", "--robot", "direct_drive_2dof", "--lock", "=1"], 2,
                                ("--lock", "joint name is missing")),
    "effort_limit_option_twice": Case(["track", "--robot", "direct_drive_2dof", "--effort-limit",
                                       "joint1=5,joint1=50"], 2,
                                      ("--effort-limit", "joint 'joint1' twice")),
    "file_and_robot": Case(["track", "{tmp}/exp.toml", "--robot", "ur5"], 2,
                           ("give an experiment file", "--robot"), {"exp.toml": EXPERIMENT}),
    "robot_unknown_option": Case(["track", "--robot", "r2d2"], 2, ("'r2d2'",)),
    "disk_full_after_the_run": Case(["track", "{tmp}/exp.toml", "--no-progress", "--out",
                                     "{tmp}/run.npz"], 3,
                                    ("run.npz", "No space left on device", "went to"),
                                    {"exp.toml": EXPERIMENT}, _disk_full),
    # -- reproduce --------------------------------------------------------------------------------
    "reproduce_out_a_file": Case(["reproduce", "--out", "{tmp}/exp.toml", "--no-progress"], 2,
                                 ("--out", "exp.toml", "is a file, not a folder"),
                                 {"exp.toml": EXPERIMENT}),
    "reproduce_duration_zero": Case(["reproduce", "--duration", "0", "--out", "{tmp}/paper"],
                                    2, ("--duration", "0")),
    "reproduce_duration_1e9": Case(["reproduce", "--duration", "1e9", "--no-progress", "--out",
                                    "{tmp}/paper"], 2, ("duration", "1e+09")),
    "reproduce_duration_1e-300": Case(["reproduce", "--duration", "1e-300", "--no-progress",
                                       "--out", "{tmp}/paper"], 2, ("1e-300",)),
    # -- certify ----------------------------------------------------------------------------------
    "certify_margin_two": Case(["certify", "{tmp}/exp.toml", "--margin", "2"], 2,
                               ("--margin", "2"), {"exp.toml": EXPERIMENT}),
    "certify_design_out_suffix": Case(["certify", "{tmp}/exp.toml", "--design", "--out",
                                       "{tmp}/gains.txt"], 2, ("--out", "gains.txt", ".toml"),
                                      {"exp.toml": EXPERIMENT}),
    "certify_out_without_design": Case(["certify", "{tmp}/exp.toml", "--out", "{tmp}/gains.toml"],
                                       2, ("--out goes with --design", "nothing is designed or "
                                           "written", "add --design"), {"exp.toml": EXPERIMENT}),
    "certify_uniform_without_design": Case(["certify", "{tmp}/exp.toml", "--uniform", "--keep",
                                            "ratio"], 2, ("--uniform, --keep go with --design",),
                                           {"exp.toml": EXPERIMENT}),
    "certify_time_limit_without_tight": Case(["certify", "{tmp}/exp.toml", "--time-limit", "5"],
                                             2, ("--time-limit", "add --method tight"),
                                             {"exp.toml": EXPERIMENT}),
    "certify_json_a_folder": Case(["certify", "{tmp}/exp.toml", "--json", "{tmp}/c.json"], 2,
                                  ("--json", "c.json", "is a folder"), {"exp.toml": EXPERIMENT},
                                  lambda tmp, mp: (tmp / "c.json").mkdir()),
    "certify_kp_nan": Case(["certify", "{tmp}/exp.toml"], 2, ("kp", "joint2", "nan"),
                           {"exp.toml": exp(("kp = [4.5, 4.0]", "kp = [4.5, nan]"))}),
    # -- compare ----------------------------------------------------------------------------------
    "compare_out_a_file": Case(["compare", "{tmp}/exp.toml", "--no-progress", "--out",
                                "{tmp}/notes.txt"], 2,
                               ("--out", "notes.txt", "is a file, not a folder"),
                               {"exp.toml": EXPERIMENT, "notes.txt": "a file\n"}),
    "compare_out_the_experiment": Case(["compare", "{tmp}/exp.toml", "--no-progress", "--out",
                                        "{tmp}/exp.toml"], 2,
                                       ("--out", "exp.toml", "is the experiment file"),
                                       {"exp.toml": EXPERIMENT}),
    "compare_out_figure_a_folder": Case(["compare", "{tmp}/exp.toml", "--no-progress", "--out",
                                         "{tmp}/cmp"], 2,
                                        ("--out", "cmp/compare.png", "is a folder"),
                                        {"exp.toml": EXPERIMENT},
                                        lambda tmp, mp: (tmp / "cmp" / "compare.png").mkdir(
                                            parents=True)),
    "certify_robot_a_device": Case(["certify", "--robot", "/dev/null"], 2,
                                   ("/dev/null", "not a regular file", ".urdf")),
    "certify_robot_empty_name": Case(["certify", "--robot", ""], 2,
                                     ("unknown robot ''", "boundtrack robots")),
    # -- view -------------------------------------------------------------------------------------
    "view_missing_run": Case(["view", "{tmp}/missing.npz", "--html", "{tmp}/v.html"], 2,
                             ("missing.npz", "no such run file")),
    "view_speed_1e-300": Case(["view", "{tmp}/run.npz", "--speed", "1e-300", "--html",
                               "{tmp}/v.html"], 2, ("speed", "1e-300"), setup=_runs),
    "view_speed_zero": Case(["view", "{tmp}/run.npz", "--speed", "0"], 2, ("--speed", "0"),
                            setup=_runs),
    "view_fps_negative": Case(["view", "{tmp}/run.npz", "--fps", "-1"], 2, ("--fps", "-1"),
                              setup=_runs),
    "view_port_70000": Case(["view", "{tmp}/run.npz", "--port", "70000"], 2,
                            ("--port", "70000", "0..65535"), setup=_runs),
    "view_at_negative": Case(["view", "{tmp}/run.npz", "--at", "-1"], 2, ("--at", "-1"),
                             setup=_runs),
    "view_at_without_screenshot": Case(["view", "{tmp}/run.npz", "--at", "1", "--html",
                                        "{tmp}/v.html"], 2,
                                       ("--at goes with --screenshot", "add --screenshot"),
                                       setup=_runs),
    "view_open_with_html": Case(["view", "{tmp}/run.npz", "--html", "{tmp}/v.html", "--open"], 2,
                                ("--open is for serving the replay live", "--html"),
                                setup=_runs),
    "view_cut_run": Case(["view", "{tmp}/cut.npz", "--html", "{tmp}/v.html"], 2,
                         ("cut.npz", "not a readable .npz run file"), setup=_runs),
    "view_not_a_run": Case(["view", "{tmp}/other.npz", "--html", "{tmp}/v.html"], 2,
                           ("other.npz", "not a boundtrack run", "missing arrays"), setup=_runs),
    "view_metadata_a_list": Case(["view", "{tmp}/listmeta.npz", "--html", "{tmp}/v.html"], 2,
                                 ("listmeta.npz", "metadata", "list"), setup=_runs),
    "view_html_suffix": Case(["view", "{tmp}/run.npz", "--html", "{tmp}/v.txt"], 2,
                             ("--html", "v.txt", ".html"), setup=_runs),
    "view_urdf_gone": Case(["view", "{tmp}/lost.npz", "--html", "{tmp}/v.html"], 2,
                           ("own/arm.urdf", "does not exist here", "--robot"), setup=_runs),
    "view_robot_a_bad_urdf": Case(["view", "{tmp}/run.npz", "--robot", "{tmp}/bad.urdf", "--html",
                                   "{tmp}/v.html"], 2,
                                  ("robot given for this run (--robot) could not be used",
                                   "bad.urdf: link 'link2'", "the arm the run was made with"),
                                  {"bad.urdf": URDF.read_text().replace('<mass value="2.0"/>',
                                                                        '<mass value="-2"/>')},
                                  setup=_runs),
    "view_unknown_robot": Case(["view", "{tmp}/run.npz", "--robot", "no_such_arm", "--html",
                                "{tmp}/v.html"], 2, ("'no_such_arm'",), setup=_runs),
    # -- plot -------------------------------------------------------------------------------------
    "plot_missing_run": Case(["plot", "{tmp}/missing.npz", "--out", "{tmp}/figs"], 2,
                             ("missing.npz", "no such run file")),
    "plot_a_folder": Case(["plot", "{tmp}/runs.npz", "--out", "{tmp}/figs"], 2,
                          ("runs.npz: is a folder", "run file (.npz)"),
                          setup=lambda tmp, mp: (tmp / "runs.npz").mkdir()),
    "view_a_device": Case(["view", "/dev/null", "--html", "{tmp}/v.html"], 2,
                          ("/dev/null: is not a regular file", "run file (.npz)")),
    "plot_not_a_run": Case(["plot", "{tmp}/other.npz", "--out", "{tmp}/figs"], 2,
                           ("other.npz", "not a boundtrack run"), setup=_runs),
    "plot_out_a_file": Case(["plot", "{tmp}/run.npz", "--out", "{tmp}/run.npz"], 2,
                            ("--out", "run.npz", "is a file, not a folder"), setup=_runs),
    "plot_figure_a_folder": Case(["plot", "{tmp}/run.npz", "--out", "{tmp}/figs"], 2,
                                 ("--out", "figs/run_torque.png", "is a folder"),
                                 setup=lambda tmp, mp: (_runs(tmp, mp), (
                                     tmp / "figs" / "run_torque.png").mkdir(parents=True))),
    # -- robots -----------------------------------------------------------------------------------
    "robots_unknown_name": Case(["robots", "r2d2"], 2, ("'r2d2'",)),
    # -- sweep ------------------------------------------------------------------------------------
    "sweep_samples_1e9": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out", "--workers",
                               "0"], 2, ("2,000,000,000 members", "--yes", "hours"),
                              {"sweep.toml": sweep(("samples = 2", "samples = 1e9"))}),
    "sweep_workers_1000": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out", "--workers",
                                "1000"], 2, ("--workers 1000 would start 1000 worker processes",
                                             "--yes"),
                               {"sweep.toml": sweep(("samples = 2", "samples = 1000"),
                                                    ("batch_size = 2", "batch_size = 1"))}),
    "sweep_samples_1e308": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out", "--workers",
                                 "0"], 2, ("[sweep] samples = 1e+308", "at most"),
                                {"sweep.toml": sweep(("samples = 2", "samples = 1e308"))}),
    "sweep_encoder_counts_1e308": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out",
                                        "--workers", "0"], 2,
                                       ("[grid] encoder_counts[0]", "1e+308", "at most"),
                                       {"sweep.toml": sweep((
                                           'controller = ["liu_zhu", "msc"]',
                                           'encoder_counts = [1e308]'))}),
    "sweep_grid_of_1e8": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out", "--workers",
                               "0"], 2, ("100,000,000 members", "--yes"),
                              {"sweep.toml": sweep(
                                  ("samples = 2", "samples = 1"),
                                  ("[random]\nmass_error = { uniform = [-0.2, 0.2] }\n", ""),
                                  ('controller = ["liu_zhu", "msc"]',
                                   "payload = [" + ", ".join(f"{i * 1e-4:.4f}" for i in range(
                                       10_000)) + "]\nnoise = [" + ", ".join(
                                       f"{i * 1e-9:.9f}" for i in range(10_000)) + "]"))}),
    "sweep_scheduler_not_a_url": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out",
                                       "--scheduler", "not a url"], 2,
                                      ("--scheduler", "'not a url'", "tcp://HOST:PORT"),
                                      {"sweep.toml": SWEEP}),
    "sweep_scheduler_and_workers": Case(["sweep", "{tmp}/sweep.toml", "--scheduler",
                                         "tcp://127.0.0.1:9", "--workers", "2"], 2,
                                        ("--workers", "--scheduler"), {"sweep.toml": SWEEP}),
    "sweep_workers_negative": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out",
                                    "--workers", "-1"], 2, ("--workers", "-1"),
                                   {"sweep.toml": SWEEP}),
    "sweep_misspelt_key": Case(["sweep", "{tmp}/sweep.toml"], 2, ("'sampels'", "[sweep]"),
                               {"sweep.toml": sweep(("samples = 2", "sampels = 2"))}),
    "sweep_seed_negative": Case(["sweep", "{tmp}/sweep.toml"], 2, ("seed", "-1"),
                                {"sweep.toml": sweep(("seed = 3", "seed = -1"))}),
    "sweep_batch_size_zero": Case(["sweep", "{tmp}/sweep.toml"], 2, ("batch_size", "0"),
                                  {"sweep.toml": sweep(("batch_size = 2", "batch_size = 0"))}),
    "sweep_unknown_robot": Case(["sweep", "{tmp}/sweep.toml"], 2, ("'r2d2'",),
                                {"sweep.toml": sweep(('name = "direct_drive_2dof"',
                                                      'name = "r2d2"'))}),
    "sweep_kp_text": Case(["sweep", "{tmp}/sweep.toml"], 2, ("[base]", "kp", "'strong'"),
                          {"sweep.toml": sweep(("kp = [4.5, 4.0]", 'kp = "strong"'))}),
    "sweep_unknown_distribution": Case(["sweep", "{tmp}/sweep.toml"], 2,
                                       ("[random] mass_error", "uniformly", "uniform"),
                                       {"sweep.toml": sweep(("{ uniform =", "{ uniformly ="))}),
    "sweep_grid_mixes_numbers_and_lists": Case(["sweep", "{tmp}/sweep.toml", "--out",
                                                "{tmp}/out", "--workers", "0"], 2,
                                               ("[grid] e0", "mixes numbers", "all as lists"),
                                               {"sweep.toml": sweep((
                                                   'controller = ["liu_zhu", "msc"]',
                                                   'e0 = [[0.1, 0.2], 0.1]'))}),
    "sweep_heatmap_not_an_axis": Case(["sweep", "{tmp}/sweep.toml"], 2,
                                      ("[report] heatmap", "'kq'"),
                                      {"sweep.toml": SWEEP + '\n[report]\nheatmap = ["kq", '
                                                             '"controller"]\n'}),
    "sweep_nested_1e5_deep": Case(["sweep", "{tmp}/sweep.toml"], 2,
                                  ("sweep.toml", "nested too deeply"),
                                  {"sweep.toml": "x = " + "[" * 100_000 + "]" * 100_000}),
    "sweep_name_a_path": Case(["sweep", "{tmp}/sweep.toml", "--workers", "0", "--no-progress"], 2,
                              ("sweep.toml", "[sweep] name '../../escape'", "not a folder name",
                               "--out"),
                              {"sweep.toml": sweep(('name = "corpus"',
                                                    'name = "../../escape"'))}),
    # a rate the simulators refuse failed in the first batch, after the folder was made
    "sweep_rate_below_1_hz": Case(["sweep", "{tmp}/sweep.toml", "--workers", "0",
                                   "--no-progress"], 2,
                                  ("sweep.toml: member 0", "rate = 0.5 Hz", "at least 1 Hz"),
                                  {"sweep.toml": sweep(('controller = ["liu_zhu", "msc"]',
                                                        'controller = ["liu_zhu", "msc"]\n'
                                                        'rate = [0.5]'))}),
    "sweep_rate_1e12_hz": Case(["sweep", "{tmp}/sweep.toml", "--workers", "0",
                                "--no-progress"], 2,
                               ("sweep.toml: member 0", "1e+12 Hz", "GiB", "lower the rate"),
                               {"sweep.toml": sweep(('controller = ["liu_zhu", "msc"]',
                                                     'controller = ["liu_zhu", "msc"]\n'
                                                     'rate = [1e12]'))}),
    # a misspelt payload frame was refused by the first batch (after the folder was made), or
    # not at all when no member carried a payload
    "sweep_payload_frame_misspelt": Case(["sweep", "{tmp}/sweep.toml", "--workers", "0",
                                          "--no-progress"], 2,
                                         ("sweep.toml [setup] payload_frame", "'tol'",
                                          "did you mean 'tool'?"),
                                         {"sweep.toml": sweep(("duration = 0.1",
                                                               'duration = 0.1\n'
                                                               'payload_frame = "tol"'))}),
    # the file and table were said twice: "sweep.toml [setup] trajectory: sweep.toml [setup]
    # trajectory: unknown key ..."
    "sweep_trajectory_parameter_unknown": Case(["sweep", "{tmp}/sweep.toml", "--workers", "0",
                                                "--no-progress"], 2,
                                               ("error: sweep.toml [setup] trajectory: unknown "
                                                "key 'omega' in [trajectory]",),
                                               {"sweep.toml": sweep(("duration = 0.1",
                                                                     'duration = 0.1\n'
                                                                     'trajectory = { type = '
                                                                     '"paper", omega = 1.0 }'))}),
    # a robot given as a number was said to be missing ("robot is required")
    "sweep_robot_a_number": Case(["sweep", "{tmp}/sweep.toml", "--workers", "0",
                                  "--no-progress"], 2,
                                 ("sweep.toml [setup]: robot must be a table, got 5",
                                  '[setup.robot] name = "ur5"'),
                                 {"sweep.toml": sweep(('[setup.robot]\nname = "direct_drive_2dof"',
                                                       "robot = 5"))}),
    "sweep_name_a_list": Case(["sweep", "{tmp}/sweep.toml", "--workers", "0", "--no-progress"], 2,
                              ("sweep.toml", "[sweep] name must be a name in quotes", "['a']",
                               'name = "sweep"'),
                              {"sweep.toml": sweep(('name = "corpus"', 'name = ["a"]'))}),
    "sweep_name_empty": Case(["sweep", "{tmp}/sweep.toml", "--workers", "0", "--no-progress"], 2,
                             ("[sweep] name ''", "not a folder name", "'sweep'"),
                             {"sweep.toml": sweep(('name = "corpus"', 'name = ""'))}),
    "sweep_out_a_file": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/sweep.toml",
                              "--workers", "0"], 2, ("--out", "sweep.toml", "is a file"),
                             {"sweep.toml": SWEEP}),
    "sweep_summary_a_folder": Case(["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out",
                                    "--workers", "0", "--no-progress"], 2,
                                   ("--out", "out/summary.md", "is a folder"),
                                   {"sweep.toml": SWEEP},
                                   lambda tmp, mp: (tmp / "out" / "summary.md").mkdir(
                                       parents=True)),
    "sweep_resumed_after_the_urdf_changed": Case(
        ["sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out", "--workers", "0", "--no-progress"],
        2, ("the URDF arm.urdf changed since the parts in", "sha256", "delete"),
        {"sweep.toml": sweep(('[setup.robot]\nname = "direct_drive_2dof"',
                              '[setup.robot]\npath = "arm.urdf"'))}, _swept),
}


def test_the_corpus_is_large_enough() -> None:
    assert len(CASES) >= 60
    assert {c.argv[0] for c in CASES.values()} == {"track", "reproduce", "certify", "view",
                                                   "plot", "robots", "sweep", "compare"}


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.lstat().st_size, p.lstat().st_mtime_ns)
            for p in root.rglob("*")}


def _status(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own errors (usage line, exit 2)
        return int(exc.code or 0)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                   capsys: pytest.CaptureFixture[str]) -> None:
    case = CASES[name]
    monkeypatch.chdir(tmp_path)  # default outputs (results/...) land here too
    for file, content in case.files.items():
        target = tmp_path / file
        if isinstance(content, bytes):
            target.write_bytes(content)
        else:
            target.write_text(content)
    if case.setup is not None:
        case.setup(tmp_path, monkeypatch)
    argv = [a.format(tmp=tmp_path) for a in case.argv]
    before = _snapshot(tmp_path)
    dev_null = os.lstat("/dev/null")
    capsys.readouterr()
    status = _status(argv)
    out, err = capsys.readouterr()
    assert status == case.status, (status, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = [ln for ln in err.splitlines() if ln.startswith("boundtrack ")]
    assert lines, err
    message = err.replace(str(tmp_path) + "/", "")
    for needle in case.needles:
        assert needle in message, (needle, err)
    after = _snapshot(tmp_path)
    assert after == before, sorted(set(after.items()) ^ set(before.items()))
    assert os.lstat("/dev/null").st_rdev == dev_null.st_rdev  # still the device
    if name == "disk_full_after_the_run":  # the run was kept elsewhere: remove it
        kept = re.search(r"went to (\S+\.npz)", err)
        assert kept, err
        Path(kept.group(1)).unlink()
