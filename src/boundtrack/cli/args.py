"""The ``boundtrack`` command line: every subcommand's arguments and their validators.

Only argparse here, so ``boundtrack --help`` and every command start without loading what other
commands need; :mod:`boundtrack.cli.main` parses with :func:`build_parser` and then imports the
one command module that runs (``boundtrack.cli.<command>.run(args)``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .._io import folder_problem, user_path
from .._version import __version__
from ..plots.names import FIGURES, FORMATS


def _path(text: str) -> Path:
    """A file or folder given on the command line, ``~`` read as the shell reads it (also where
    the shell leaves it: ``--out=~/runs/a.npz``, or quoted)."""
    return user_path(text)


def _package_dir(text: str) -> Path:
    """``--package-dir``: a folder that exists (a typo would otherwise only show as meshes
    missing from the picture)."""
    path = user_path(text)
    problem = folder_problem(path)
    if problem is not None:
        raise argparse.ArgumentTypeError(
            f"{text}: {problem}; give a folder holding a package the meshes name "
            "(package://NAME/... is read from DIR/NAME/...)")
    return path


def _robot(text: str) -> str:
    """``--robot``: an arm's name as given, or a URDF path with a leading ``~`` expanded."""
    return str(user_path(text)) if text.startswith("~") else text


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port {value} is outside 0..65535")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text} s: must be >= 0")
    return value


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text}: must be > 0")
    return value


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    try:
        width, height = (int(v) for v in parts) if len(parts) == 2 else (0, 0)
    except ValueError:
        width = height = 0
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not WIDTHxHEIGHT in pixels, each 16..8192 (e.g. 1280x720)"
        )
    return width, height


def offsets(text: str) -> list[float]:
    """``--offsets`` text: positive numbers separated by commas, ``0.1,0.5,1,2`` [rad, m on
    prismatic joints]."""
    parts = [x.strip() for x in text.split(",") if x.strip()]
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if not values or not all(0.0 < v < float("inf") for v in values):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a list of positive numbers [rad, m on prismatic joints], e.g. "
            "0.1,0.5,1,2")
    return values


def add_experiment_arguments(p: argparse.ArgumentParser, robot_help: str) -> None:
    """The positional experiment file and ``--robot NAME`` (give one of the two)."""
    p.add_argument("config", nargs="?", type=_path, help="experiment file (.toml)")
    p.add_argument("--robot", type=_robot, help=robot_help)
    p.add_argument("--effort-limit", type=joint_values, default=None, metavar="TAU",
                   help="override the effort limits tau_M [N.m, N for prismatic joints]: one "
                   "number for every joint, a list 50,50,20, or joint=value pairs "
                   "shoulder=50,elbow=20 (joints left out keep their URDF limit)")
    p.add_argument("--lock", type=joint_positions, default=None, metavar="JOINT=VALUE",
                   help="hold joints fixed [rad or m], besides those the arm locks by default "
                   "(the Panda's fingers): joint=value pairs wrist_3_joint=0,elbow_joint=1.2")
    p.add_argument("--within-limits", action="store_true",
                   help="certify only configurations inside the joint limits (gravity bounded "
                   "over the position-limit box; TOML [certify] within_limits = true). The "
                   "default experiment does so by itself when the bound over all "
                   "configurations leaves no torque, and says so")
    p.add_argument("--compensate-coulomb", action="store_true",
                   help="add the URDF's dry friction F_c tanh(q̇d / v_s) to the law's "
                   "feedforward (TOML compensate_coulomb = true): for a joint whose F_c is more "
                   "than its feedback can push; the certificate counts it, default gains leave "
                   "room for it")


#: How a joint whose name holds '=' or ',' is given, for the messages of --effort-limit, --lock.
_NAMES_HINT = ("a joint name may hold '=' and ',' (the value is the number after the last '='); "
               "a name these options cannot take goes in an experiment file's [robot] table: "
               "{key} = {{ \"NAME\" = {value} }}")


def joint_values(text: str) -> float | list[float] | dict[str, float]:
    """``--effort-limit`` text: ``50``, ``50,50,20`` or ``shoulder=50,elbow=20`` (joint names
    may hold '=' and ',': :func:`_pairs`)."""
    parts = [x.strip() for x in text.split(",") if x.strip()]
    if not parts:
        raise argparse.ArgumentTypeError("give a number, a list 50,20 or joint=value pairs")
    forms = ("is not a number, a list of numbers (50,20) or joint=value pairs "
             "(shoulder=50,elbow=20) [N.m or N]")
    if any("=" in x for x in parts):
        return _pairs(text, forms, _NAMES_HINT.format(key="effort_limit", value="50.0"))
    try:
        values = [float(x) for x in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} {forms}") from None
    return values[0] if len(values) == 1 else values


def joint_positions(text: str) -> dict[str, float]:
    """``--lock`` text: ``wrist_3_joint=0,elbow_joint=1.2`` [rad or m] (joint names may hold
    '=' and ',': :func:`_pairs`)."""
    return _pairs(text, "is not joint=value pairs [rad or m], e.g. "
                  "wrist_3_joint=0,elbow_joint=1.2",
                  _NAMES_HINT.format(key="locked_joints", value="0.0"))


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _pairs(text: str, forms: str, hint: str) -> dict[str, float]:
    """{joint: value} of ``joint=value`` parts separated by commas. A joint's name may hold '='
    (the value is the number after the last one) and ',' (a piece with no number after an '='
    belongs to the next piece's name: ``a,b=1`` is joint 'a,b'). A joint given twice, a piece
    without '=value', a name missing or a value that is not a number is refused, saying
    ``forms`` (what the option takes) and ``hint`` (how other names are given)."""

    def refuse(why: str, part: str | None = None) -> argparse.ArgumentTypeError:
        # the hint when a name holding '=' or ',' may be meant
        odd = part is not None and (part.count("=") != 1 or "," in part)
        return argparse.ArgumentTypeError(f"{text!r} {forms}: {why}" + (f"; {hint}" if odd
                                                                          else ""))

    out: dict[str, float] = {}
    held = ""  # the start of a name that holds ','
    for piece in text.split(","):
        if not held and not piece.strip():
            continue  # a stray comma
        part = f"{held},{piece}" if held else piece
        key, eq, value = part.rpartition("=")
        if not eq or not _number(value):
            if _number(part) or not part.strip():
                raise refuse(f"{part.strip()!r} is not a joint=value pair")
            held = part
            continue
        held, key = "", key.strip()
        if not key:
            raise argparse.ArgumentTypeError(f"{text!r}: a joint name is missing before '='")
        if key in out:
            raise argparse.ArgumentTypeError(f"{text!r} gives joint {key!r} twice; give it once")
        out[key] = float(value)
    if held:  # what is left has no number after an '='
        name, eq, value = held.rpartition("=")
        raise refuse(f"the value {value.strip()!r} of joint {name.strip()!r} is not a number"
                     if eq else f"{held.strip()!r} has no '=value'", held)
    if not out:
        raise refuse("no joint given")
    return out


def add_reproduce(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's 2-DOF study (Table 2, Figs. 1-5)",
        description="Run the 2-DOF study of Liu & Zhu (2009) as printed and write table2.csv, "
        "table2.md, fig1.png ... fig5.png and runs/<controller>.npz.",
    )
    p.add_argument(
        "--out",
        type=_path,
        default=Path("results/paper_2dof"),
        help="output folder (default: results/paper_2dof); only the files above are written "
        "in it, replacing those of an earlier run, other files are left alone",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulated time T [s] (default: the paper's 10 s)",
    )
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    p.add_argument(
        "--view",
        action="store_true",
        help="open the proposed controller's run in the browser viewer when done",
    )


def add_track(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "track",
        help="track a trajectory on any arm (TOML experiment or --robot NAME)",
        description="Simulate Eq. (14) tracking a trajectory, print per-joint metrics and the "
        "final error, and save the run (.npz, loadable with boundtrack.load_run). With --robot "
        "NAME and no file, a default trajectory and gains derived from the arm's limits are used.",
    )
    add_experiment_arguments(p, "an arm name (boundtrack robots) for the default experiment")
    p.add_argument("--out", type=_path, default=None,
                   help="run file (default: results/track/<experiment>.npz)")
    p.add_argument("--duration", type=float, default=None, help="override the duration [s]")
    p.add_argument("--mode", choices=("sampled", "continuous"), default=None,
                   help="override sampled-data / continuous-time simulation")
    p.add_argument("--rate", type=float, default=None, help="override the control rate [Hz]")
    p.add_argument("--write-config", type=_path, default=None,
                   help="also write the experiment actually run as TOML")
    p.add_argument("--view", action="store_true",
                   help="replay the run in the browser viewer when done")
    p.add_argument("--json", type=_path, default=None, metavar="OUT.json",
                   help="also write what was run and measured as JSON (metrics per joint with "
                   "units, gains, certified bound, convergence, paths of the files written; "
                   "for a run that fails, success false, the error and what was kept)")
    p.add_argument("--plot", action="store_true",
                   help="also draw the run's figures (error, tracking, torque, filter) as PNG "
                   "next to the run file (boundtrack plot draws them from a saved run)")
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")


def add_certify(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "certify",
        help="certify that the torques stay inside the effort limits (Eq. (16))",
        description="Bound each joint's torque from above before running (Eqs. (15)-(16)) and "
        "compare it with tau_iM. Exit status 0 when every joint is certified, 1 when any is not. "
        "--design proposes the largest gains that keep the bound with a margin, as TOML.",
    )
    add_experiment_arguments(p, "certify the default experiment of an arm (boundtrack robots)")
    p.add_argument("--margin", type=float, default=None,
                   help="required fraction of tau_M left free (default: the file's, else 0; "
                   "0.05 with --design)")
    p.add_argument("--design", action="store_true",
                   help="write the largest gains that keep the bound with the margin")
    p.add_argument("--uniform", action="store_true",
                   help="with --design: one factor for all joints (default: per joint)")
    p.add_argument("--eq16", action="store_true",
                   help="with --design: keep the printed Eq. (16) (terms maximized separately) "
                   "instead of the certified bound")
    p.add_argument("--no-progress", action="store_true",
                   help="with --method tight: do not show the search's progress")
    p.add_argument("--keep", choices=("damping", "ratio"), default="damping",
                   help="with --design: keep each joint's damping ratio k_d/sqrt(k_p) (default; "
                   "more room, more bandwidth) or its k_p/k_d ratio")
    p.add_argument("--out", type=_path, default=None,
                   help="with --design: TOML file to write (default: results/certify/"
                   "<experiment>_designed.toml)")
    p.add_argument("--attained", action="store_true",
                   help="also sample configurations to show how tight the bounds are")
    p.add_argument("--method", choices=("analytic", "tight"), default="analytic",
                   help="how the model part of the bound is obtained: 'analytic' (default; "
                   "triangle inequality along the tree, in milliseconds) or 'tight' (a branch "
                   "and bound over (q, t), up to --time-limit; reports per joint the bound, the "
                   "best value the arm attains, where, and their ratio; --design then recovers "
                   "the slack as gain)")
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="with --method tight: the bound's wall time, its analytic part and last "
                   "local searches included (default 60 s); the bound stays guaranteed when it "
                   "runs out, only less tight")
    p.add_argument("--json", type=_path, default=None, help="also write the certificate as JSON")
    p.set_defaults(duration=None)


def add_robots(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robots",
        help="list the arms known to work, with DOF and limits",
        description="List the arms boundtrack knows by name (its own 2-DOF arm and fixed-base "
        "arms of example-robot-data), each with its DOF and per-joint limits.",
    )
    p.add_argument("name", nargs="?", type=_robot,
                   help="show one arm's joints in detail: a name or a URDF file's path")
    p.add_argument("--json", action="store_true",
                   help="print the list (or the one arm) as JSON, every limit with its unit")


def add_view(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "view",
        help="replay a run in the browser (meshcat), live or as one HTML file",
        description="Replay RUN.npz as a meshcat animation: the arm at q(t), a translucent ghost "
        "at the desired q_d(t), and the actual and desired end-effector paths. Without --html it "
        "serves the replay at http://127.0.0.1:PORT/ (this machine only) until Ctrl-C; with "
        "--html it writes one self-contained page that opens offline. The page's Animations "
        "panel plays, pauses and scrubs (time) the replay.",
    )
    p.add_argument("run", type=_path, metavar="RUN.npz", help="a run saved by boundtrack")
    p.add_argument(
        "--html", type=_path, metavar="OUT.html", help="write one self-contained HTML file instead"
    )
    p.add_argument(
        "--port",
        type=_port,
        default=None,
        help="port on 127.0.0.1 (default: 7000, or the next free one; 0: any free port)",
    )
    p.add_argument(
        "--speed",
        type=_positive,
        default=1.0,
        help="run seconds per playback second (default: 1, real time)",
    )
    p.add_argument(
        "--fps", type=_positive, default=30.0, help="animation frames per second (default: 30)"
    )
    p.add_argument("--no-ghost", action="store_true", help="do not draw the arm at q_d(t)")
    p.add_argument(
        "--no-paths", action="store_true", help="do not draw the end-effector paths"
    )
    p.add_argument(
        "--ee-frame", metavar="FRAME", help="frame whose path is drawn (default: the arm's tip)"
    )
    p.add_argument(
        "--robot",
        type=_robot,
        metavar="NAME_OR_URDF",
        help="the robot of the run, when its recorded URDF is not on this machine",
    )
    p.add_argument(
        "--package-dir",
        action="append",
        type=_package_dir,
        default=[],
        metavar="DIR",
        help="folder searched for package:// meshes (repeatable)",
    )
    p.add_argument(
        "--serve-for",
        type=_seconds,
        default=None,
        metavar="SECONDS",
        help="stop serving after this many seconds (default: until Ctrl-C)",
    )
    p.add_argument("--open", action="store_true", help="open the URL in the default browser")
    p.add_argument(
        "--screenshot",
        type=_path,
        metavar="OUT.png",
        help="save a PNG of the replay (headless Chromium via Playwright) instead of serving",
    )
    p.add_argument(
        "--at",
        type=_seconds,
        default=None,
        metavar="SECONDS",
        help="playback time of --screenshot [s] (the run's time divided by --speed; default: "
        "the middle of the replay)",
    )
    p.add_argument(
        "--size",
        type=_size,
        default=None,
        metavar="WxH",
        help="width and height of --screenshot in pixels (default: 1000x640)",
    )


def add_sweep(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "sweep",
        help="run a gain / robustness sweep (grid or random members), resumable",
        description="Simulate and score every member of SWEEP.toml (gains, initial errors, model "
        "errors, payload, encoder effects, control rate) and write DIR/results.parquet, "
        "DIR/summary.md and plots. An interrupted sweep resumes where it stopped when run "
        "again with the same --out. Needs the sweep extra: pip install 'boundtrack[sweep]' "
        "(from a package index) or pip install '.[sweep]' (in a checkout).",
    )
    p.add_argument("file", type=_path, metavar="SWEEP.toml", help="the sweep file")
    p.add_argument(
        "--out",
        type=_path,
        default=None,
        metavar="DIR",
        help="output folder (default: results/sweeps/<sweep name>)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the batches on the Dask cluster whose scheduler listens at ADDRESS "
        "(e.g. tcp://127.0.0.1:8786) instead of local worker processes",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes (default: the number of CPUs; 0: run in this process)",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="run a very large sweep (over a million members, or over an hour estimated on "
        "this machine), or more than 4 worker processes per core, without asking for this "
        "confirmation",
    )
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")


def add_plot(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "plot",
        help="draw a run's error, tracking, torque and filter figures (several runs compared)",
        description="Draw the figures of saved runs (.npz from track, reproduce or "
        "boundtrack.Run.save): the tracking error with its settling band, q against q_d, the "
        "torque against +-tau_M and the certified bound, and the filter output xi against the "
        "velocity error, one file per figure, in each joint's units (rad or m, N.m or N). "
        "Several runs of one arm are drawn on the same panels. Files: <stem>_<figure>.<format> "
        f"for the figures {', '.join(FIGURES)}.",
    )
    p.add_argument("runs", nargs="+", type=_path, metavar="RUN.npz", help="saved run file(s)")
    p.add_argument("--out", type=_path, default=None,
                   help="folder of the figures (default: the first run's folder)")
    p.add_argument("--format", choices=FORMATS, default="png",
                   help="file format of the figures (default: png)")


def add_compare(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "compare",
        help="run the bounded law beside computed torque, PD+ and saturated PD + gravity",
        description="Run the experiment's initial error and larger ones (--offsets, clipped to "
        "the joint limits) with the bounded law under certified gains and with each baseline "
        "tuned to the same linearised bandwidth, all clipped at tau_M and sampled at the "
        "experiment's rate; write a table (CSV, Markdown) and a figure of error and torque.",
    )
    add_experiment_arguments(p, "an arm name (boundtrack robots) for its default experiment")
    p.add_argument("--out", type=_path, default=None,
                   help="folder for compare.csv, compare.md, compare.png "
                   "(default: results/compare/<experiment>)")
    p.add_argument("--offsets", type=offsets, default=None, metavar="D1,D2,...",
                   help="initial offsets from q_d(0) [rad, m on prismatic joints], clipped to "
                   "the joint limits (default: 0.1,0.5,1,2)")
    p.add_argument("--duration", type=float, default=None, help="override the duration [s]")
    p.add_argument("--rate", type=float, default=None, help="override the control rate [Hz]")
    p.add_argument("--no-progress", action="store_true", help="do not show a progress bar")


#: Per command: example commands, and what each exit status means for it (the end of --help).
EPILOGS: dict[str, tuple[list[str], list[str]]] = {
    "reproduce": (["boundtrack reproduce",
                   "boundtrack reproduce --out paper --view",
                   "boundtrack reproduce --duration 2 --no-progress"],
                  ["0 tables, figures and runs written", "2 a bad --out or --duration",
                   "3 a run failed or a file could not be written (the results are kept in "
                   "the temp folder)"]),
    "track": (["boundtrack track examples/ur5.toml --plot",
               "boundtrack track --robot panda --json panda.json",
               "boundtrack track --robot ur5 --write-config my.toml --duration 5"],
              ["0 the run kept every torque inside its effort limit",
               "1 a torque went over its limit (the run is saved)",
               "2 bad input (file, key, name, value)",
               "3 the simulation diverged (the run up to there is saved)"]),
    "certify": (["boundtrack certify examples/paper_2dof.toml",
                 "boundtrack certify examples/ur5.toml --method tight",
                 "boundtrack certify my.toml --design --out my_designed.toml"],
                ["0 every joint certified (or, with --design, gains written)",
                 "1 some joint not certified, or with --design no gains can be (the message "
                 "names the joint and what takes its torque)",
                 "2 bad input (file, key, name, value)"]),
    "robots": (["boundtrack robots", "boundtrack robots ur5", "boundtrack robots --json"],
               ["0 listed", "2 an unknown name (the closest known ones are suggested)"]),
    "view": (["boundtrack view results/track/ur5.npz --open",
              "boundtrack view results/track/ur5.npz --html ur5.html",
              "boundtrack view results/track/ur5.npz --screenshot ur5.png --size 1280x720"],
             ["0 served until Ctrl-C (or --serve-for), or the page / screenshot written",
              "2 not a run, or a bad option", "3 the browser for --screenshot is missing"]),
    "sweep": (["boundtrack sweep examples/sweep_error_gains.toml",
               "boundtrack sweep examples/sweep_robust_2dof.toml --workers 0",
               "boundtrack sweep s.toml --scheduler tcp://127.0.0.1:8786 --out results/dask"],
              ["0 every member computed and the report written",
               "2 a bad sweep file, or --out holds a sweep of other inputs",
               "3 a missing optional dependency or an unreachable scheduler",
               "130 interrupted: the members saved are kept; run it again to go on"]),
    "plot": (["boundtrack plot results/track/ur5.npz",
              "boundtrack plot results/paper_2dof/runs/*.npz --out figures --format svg"],
             ["0 figures written", "2 a file that is not a run, or runs of different arms"]),
    "compare": (["boundtrack compare examples/ur5.toml",
                 "boundtrack compare examples/paper_2dof.toml --offsets 0.1,1 --out cmp"],
                ["0 the table and the figure written", "2 bad input",
                 "3 a run failed or a file could not be written"]),
}


class _HelpFormatter(argparse.HelpFormatter):
    """Wraps descriptions as usual; keeps the epilog's lines (examples, exit statuses)."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith("examples:"):
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def epilog(name: str) -> str:
    """The end of ``boundtrack NAME --help``: examples and exit statuses."""
    examples, statuses = EPILOGS[name]
    return ("examples:\n" + "".join(f"  {e}\n" for e in examples) + "exit status:\n"
            + "".join(f"  {s}\n" for s in statuses))


#: Subcommand name -> the function adding its parser (the module ``boundtrack.cli.<name>`` runs it).
PARSERS = {
    "reproduce": add_reproduce,
    "track": add_track,
    "certify": add_certify,
    "robots": add_robots,
    "view": add_view,
    "sweep": add_sweep,
    "plot": add_plot,
    "compare": add_compare,
}


def build_parser(extra: dict[str, object] | None = None) -> argparse.ArgumentParser:
    """The ``boundtrack`` parser; ``extra`` maps more command names to functions adding theirs."""
    parser = argparse.ArgumentParser(
        prog="boundtrack",
        description="Bounded-input trajectory tracking for robot arms (Liu & Zhu 2009, Eq. (14)).",
    )
    parser.add_argument("--version", action="version", version=f"boundtrack {__version__}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    parser.set_defaults(quiet=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in {**PARSERS, **(extra or {})}.values():
        add(sub)  # type: ignore[operator]
    for name, p in sub.choices.items():
        p.add_argument("-q", "--quiet", action="store_true",
                       help="print nothing but warnings and errors (no report, no progress)")
        # also after the command (boundtrack track x.toml --debug), where errors say to add it
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show full tracebacks on errors")
        if name in EPILOGS:
            p.epilog, p.formatter_class = epilog(name), _HelpFormatter
    return parser
