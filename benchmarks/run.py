"""boundtrack's benchmark suite: measures, prints a table, writes results/benchmarks/results.json.

    python benchmarks/run.py                 # everything (a few minutes on 2 cores)
    python benchmarks/run.py --quick         # fewer repeats and smaller batches (a smoke run)
    python benchmarks/run.py --only tick,batch --out /tmp/results.json
    python benchmarks/run.py --update        # also rewrite the tracked benchmarks/results.json

Sections: ``tick``, ``throughput``, ``reproduce``, ``startup``, ``chains``, ``batch``,
``sweep``, ``certify``. Every comparison (tick / rnea, simulation / bare loop, batch / one by
one) is a ratio of two workloads timed in alternation in this process (median of repeats),
because the machine is shared and absolute times drift; absolute times are recorded beside them
(``startup`` times commands, the reproduce command and ``import boundtrack``, in alternation). The
absolute targets (wall seconds of reproduce, of the UR5 run and of certify; batched member-steps
per second) are reported as measured, with the load average at the start and the end of the run.
Nothing here is a test: the targets are reported as met or missed, never asserted.

A run writes ``--out`` (default ``results/benchmarks/results.json``, under the working folder,
outside version control); the committed record ``benchmarks/results.json``, from which the
README's Performance table is printed (``--markdown``), is rewritten only with ``--update``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
#: Where a run writes its results by default (relative to the working folder, not tracked).
DEFAULT_OUT = Path("results") / "benchmarks" / "results.json"
#: The committed record, rewritten only with --update.
TRACKED = HERE / "results.json"
sys.path.insert(0, str(HERE))

import chains  # noqa: E402
import reference  # noqa: E402
from timing import side_by_side, wall  # noqa: E402

import boundtrack as bt  # noqa: E402

SECTIONS = ("tick", "throughput", "reproduce", "startup", "chains", "batch", "sweep", "certify",
            "certificate")


# ---------------------------------------------------------------------------------------------
# machine


def machine() -> dict[str, object]:
    """What the figures were measured on."""
    import pinocchio as pin
    import scipy

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    try:
        import numba

        numba_version: str | None = numba.__version__
    except ImportError:
        numba_version = None
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=HERE, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = None
    return {
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "memory_gib": mem,
        "os": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pinocchio": pin.__version__,
        "numba": numba_version,
        "boundtrack": bt.__version__,
        "git_commit": commit,
        "load_average_at_start": list(os.getloadavg()),
        "shared": "2 cores shared with other users; figures with targets are side-by-side ratios",
    }


# ---------------------------------------------------------------------------------------------
# (c) the three 10 s simulations of `boundtrack reproduce`


def bench_reproduce(cfg: dict[str, object]) -> dict[str, object]:
    from boundtrack.paper import study as paper

    robot = bt.load_robot("direct_drive_2dof")

    def three(tol: bt.Tolerances | None = None) -> dict[str, bt.Run]:
        tol = tol or bt.Tolerances()
        return {c: paper.run_paper(c, robot=robot, tolerances=tol) for c in paper.CONTROLLERS}

    seconds, runs = wall(three, repeats=int(cfg["wall_repeats"]))
    tight = three(bt.Tolerances(rtol=1e-11, atol=1e-13))
    per_run, rms, rel = {}, {}, {}
    for c, run in runs.items():
        per_run[c] = wall(lambda c=c: paper.run_paper(c, robot=robot), repeats=1)[0]
        row, row_t = paper.table2_row(run), paper.table2_row(tight[c])
        rms[c] = {k: row[k] for k in ("rms_1", "rms_2", "rms_norm")}
        rel[c] = {k: abs(row[k] - row_t[k]) / row_t[k] for k in rms[c]}
    worst = max(v for r in rel.values() for v in r.values())
    return {
        "wall_seconds_three_runs": seconds,
        "wall_seconds_each": per_run,
        "integrator_steps": {c: r.metadata["integrator_steps"] for c, r in runs.items()},
        "rms_deg": rms,
        "rms_relative_change_10x_tighter": rel,
        "worst_rms_relative_change": worst,
        "targets": [
            _target("reproduce: three 10 s simulations [s]", seconds, "<=", 1.0),
            _target("reproduce: worst RMS change, 10x tighter tolerance", worst, "<=", 1e-3),
        ],
    }


# ---------------------------------------------------------------------------------------------
# (c') `boundtrack reproduce` as a user runs it: warm, first run after install, beside the import


def _command_seconds(cmd: list[str], env: dict[str, str] | None = None,
                     cwd: Path | None = None) -> float:
    """Wall time [s] of one run of ``cmd`` (output discarded; a failure is an error)."""
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, cwd=cwd, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _fresh_install(root: Path) -> dict[str, str]:
    """A copy of the boundtrack package under ``root`` as a fresh install has it: no bytecode,
    no numba cache (numba caches beside the sources), an empty matplotlib config folder (no font
    cache); the environment that runs it (third-party bytecode, compiled by pip, is kept)."""
    import shutil

    import boundtrack

    src = Path(boundtrack.__file__).resolve().parent
    pkg = root / "site" / "boundtrack"
    shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    if not (pkg / "models").exists():  # package data of an install; the checkout keeps it apart
        (pkg / "models").symlink_to(bt.model_path("direct_drive_2dof").parent)
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "PYTHONPYCACHEPREFIX", "MPLCONFIGDIR")}
    env.update(PYTHONPATH=str(root / "site"), MPLCONFIGDIR=str(root / "mpl"))
    return env


def bench_startup(cfg: dict[str, object]) -> dict[str, object]:
    """Wall time of the `boundtrack reproduce` command (console script, --no-progress) beside
    the same command drawing its figures in-process after the runs, `python -c "import
    boundtrack"` and a bare interpreter, timed in alternation (medians);
    and its first run after install: a fresh copy of the package (its .py files only, so
    boundtrack's bytecode and numba's cache are built) with an empty MPLCONFIGDIR (matplotlib
    builds its font cache). The first run without any bytecode at all (``pip install
    --no-compile``: numpy, scipy, matplotlib compiled too) is recorded beside it."""
    exe = Path(sys.executable).with_name("boundtrack")
    repeats = int(cfg["startup_repeats"])
    warm: dict[str, list[float]] = {"reproduce": [], "reproduce_in_process": [], "import": [],
                                    "interpreter": []}
    background = subprocess.run(
        [sys.executable, "-c", "import boundtrack.paper.background as b; print(b.available())"],
        check=True, capture_output=True, text=True).stdout.strip() == "True"
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "paper")
        # the same command with the figures drawn after the runs, in its own process: what
        # drawing them in two more processes meanwhile gains, under this load
        in_process = ("import boundtrack.paper.background as b; b.available = lambda: False; "
                      "from boundtrack.cli.main import main; "
                      f"raise SystemExit(main(['reproduce', '--out', {out!r}, '--no-progress']))")
        cases = {
            "reproduce": [str(exe), "reproduce", "--out", out, "--no-progress"],
            "reproduce_in_process": [sys.executable, "-c", in_process],
            "import": [sys.executable, "-c", "import boundtrack"],
            "interpreter": [sys.executable, "-c", "pass"],
        }
        _command_seconds(cases["reproduce"])  # bytecode, numba and font caches in place
        for _ in range(repeats):
            for name, cmd in cases.items():
                warm[name].append(_command_seconds(cmd))
    first: list[float] = []
    no_bytecode: list[float] = []
    module = [sys.executable, "-m", "boundtrack.cli", "reproduce", "--no-progress"]
    for k in range(int(cfg["first_run_repeats"])):
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            env = _fresh_install(root)
            first.append(_command_seconds(module + ["--out", str(root / "a")], env, cwd=root))
        if k == 0:
            with tempfile.TemporaryDirectory() as tmp:
                root = Path(tmp)
                env = _fresh_install(root)
                env["PYTHONPYCACHEPREFIX"] = str(root / "pyc")  # an empty bytecode cache
                no_bytecode.append(_command_seconds(module + ["--out", str(root / "a")], env,
                                                    cwd=root))
    med = {name: float(np.median(v)) for name, v in warm.items()}
    first_s = float(np.median(first))
    return {
        "command": "boundtrack reproduce --out DIR --no-progress",
        "figures": "drawn in two more processes while the runs simulate" if background
                   else "drawn in-process after the runs (no fork here)",
        "wall_seconds_warm": warm,
        "median_seconds_warm": med,
        "reproduce_minus_import_warm": med["reproduce"] - med["import"],
        "wall_seconds_first_run": first,
        "wall_seconds_first_run_no_bytecode": no_bytecode,
        "targets": [
            _target("reproduce command, warm wall time [s]", med["reproduce"], "<=", 1.5),
            _target("reproduce command, first run after install [s]", first_s, "<=", 4.0),
        ],
    }


# ---------------------------------------------------------------------------------------------
# (b) throughput against bare reference loops


def bench_throughput(cfg: dict[str, object]) -> dict[str, object]:
    from boundtrack.paper import study as paper

    robot = bt.load_robot("direct_drive_2dof")
    gains = paper.paper_gains(robot, "liu_zhu")
    traj = bt.paper_trajectory()
    T = float(cfg["throughput_duration"])
    ctrl = bt.make_controller("liu_zhu", robot, gains)
    runs: dict[str, object] = {}

    def ours() -> None:
        runs["ours"] = bt.simulate(ctrl, traj, T)

    def bare() -> None:
        runs["bare"] = reference.continuous_reference(robot, gains, traj, T)

    # two joints: the right-hand side runs the kernel's source on floats, with or without numba
    cmp = side_by_side({"boundtrack": ours, "bare": bare},
                       baseline="bare", repeats=int(cfg["wall_repeats"]), number=1)
    same = float(np.max(np.abs(runs["ours"].q - runs["bare"][1][:, : robot.nv])))
    out: dict[str, object] = {
        "continuous": {
            "robot": robot.name,
            "simulated_seconds": T,
            "throughput_sim_s_per_wall_s": {k: T / v for k, v in cmp.times.items()},
            "cost_ratio_vs_bare": cmp.ratios["boundtrack"],
            "integrator_steps": {"boundtrack": runs["ours"].metadata["integrator_steps"],
                                 "bare": runs["bare"][2]},
            "max_abs_q_difference_vs_bare_rad": same,
            **cmp.to_dict(),
        }
    }
    targets = []
    from boundtrack.sim.sampled import simulate_sampled

    out["sampled"] = {}
    for name in ("direct_drive_2dof", "ur5"):
        robot, ctrl, traj, q0, T = experiment(name)
        res: dict[str, object] = {}

        def ours_s(ctrl=ctrl, traj=traj, T=T, q0=q0, res=res) -> None:
            res["ours"] = simulate_sampled(ctrl, traj, T, q0=q0)

        def ours_np(ctrl=ctrl, traj=traj, T=T, q0=q0, res=res) -> None:
            with numpy_tick():
                res["numpy"] = simulate_sampled(ctrl, traj, T, q0=q0)

        def bare_s(robot=robot, ctrl=ctrl, traj=traj, T=T, q0=q0, res=res) -> None:
            res["bare"] = reference.sampled_reference(robot, ctrl.gains, traj, T, q0=q0)

        cmp = side_by_side({"boundtrack": ours_s, "boundtrack_numpy_tick": ours_np,
                            "bare": bare_s}, baseline="bare",
                           repeats=int(cfg["wall_repeats"]), number=1)
        diff = max(float(np.max(np.abs(getattr(res["numpy"], k) - res["bare"][k])))
                   for k in res["bare"])
        out["sampled"][name] = {
            "simulated_seconds": T,
            "rate_hz": 1000.0,
            "throughput_sim_s_per_wall_s": {k: T / v for k, v in cmp.times.items()},
            "cost_ratio_vs_bare": cmp.ratios,
            "max_abs_difference_numpy_tick_vs_bare": diff,
            **cmp.to_dict(),
        }
        targets.append(_target(f"sampled sim / bare loop, {name}", cmp.ratios["boundtrack"],
                               "<=", 1.3))
        if name == "ur5":
            targets.append(_target("sampled 10 s UR5 run at 1 kHz, wall [s]",
                                   cmp.times["boundtrack"], "<=", 1.0))
    out["targets"] = targets
    return out


# ---------------------------------------------------------------------------------------------
# (d) per-step cost against the number of joints


TICKS = 100  # sampled-data periods timed per chain


def _fit_exponent(n: list[int], cost: list[float]) -> float:
    """Slope of log(cost) against log(n) by least squares."""
    return float(np.polyfit(np.log(n), np.log(cost), 1)[0])


def bench_chains(cfg: dict[str, object]) -> dict[str, object]:
    import pinocchio as pin

    from boundtrack.sim.continuous import ClosedLoop
    from boundtrack.sim.sampled import simulate_sampled

    sizes = list(cfg["chain_sizes"])  # type: ignore[arg-type]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            robot = bt.load_urdf(chains.write_chain(Path(tmp), n))
            gains = bt.Gains.for_robot(robot, kp=0.2 * robot.effort_limit,
                                       kd=0.05 * robot.effort_limit)
            ctrl = bt.make_controller("msc", robot, gains)
            traj = chain_trajectory(n)
            loop = ClosedLoop(ctrl, traj)
            y = np.concatenate((traj.evaluate(0.3)[0] - 0.05, np.full(n, 0.1), np.zeros(n)))
            q, v = y[:n].copy(), y[n : 2 * n].copy()
            a = np.zeros(n)
            model, data = robot.model, robot.data
            ticks = TICKS
            q0 = traj.evaluate(0.0)[0] - 0.05
            cases: dict[str, Callable[[], object]] = {
                # one sampled-data step: tick + RK4 over the period + recording, per period
                "sampled_step": lambda c=ctrl, tr=traj, q0=q0: simulate_sampled(
                    c, tr, TICKS / 1000.0, q0=q0),
                "rhs": lambda loop=loop, y=y: loop(0.3, y),
                "aba": lambda m=model, d=data, q=q, v=v, a=a: pin.aba(m, d, q, v, a),
                "rnea": lambda m=model, d=data, q=q, v=v, a=a: pin.rnea(m, d, q, v, a),
            }
            cmp = side_by_side(cases, baseline="aba", repeats=int(cfg["repeats"]))
            times = dict(cmp.times)
            times["sampled_step"] /= ticks
            rows.append({"joints": n, **{f"{k}_seconds": t for k, t in times.items()}})
    exps = {k: _fit_exponent(sizes, [r[f"{k}_seconds"] for r in rows])
            for k in ("sampled_step", "rhs", "aba", "rnea")}
    return {
        "rows": rows,
        "fitted_exponent": exps,
        "fit": "least squares of log(cost) on log(joints) over all sizes",
        "targets": [
            _target("chains: sampled step cost exponent, 2-30 joints", exps["sampled_step"],
                    "<=", 1.3),
            _target("chains: continuous rhs cost exponent, 2-30 joints", exps["rhs"], "<=", 1.3),
        ],
    }


def chain_trajectory(n: int) -> bt.RampedSinusoid:
    """A paper-family trajectory for an ``n``-joint chain, inside its +-pi range [rad]."""
    k = np.arange(n)
    return bt.RampedSinusoid(offset=0.1, ramp=0.3, amplitude=0.4,
                             omega=1.0 + 0.5 * (k % 3), rate=2.0)


# ---------------------------------------------------------------------------------------------
# experiments used by several sections


EXAMPLES = HERE.parent / "examples"


def experiment(name: str):  # noqa: ANN201
    """(robot, controller, trajectory, q0, duration) of the paper's liu_zhu run or an example."""
    from boundtrack.paper import study as paper

    if name == "direct_drive_2dof":
        robot = bt.load_robot(name)
        ctrl = bt.make_controller("liu_zhu", robot, paper.paper_gains(robot, "liu_zhu"))
        return robot, ctrl, bt.paper_trajectory(), np.zeros(2), paper.DURATION
    from boundtrack.experiment.config import load_experiment

    ex = load_experiment(EXAMPLES / f"{name}.toml")
    return ex.robot, ex.controller(), ex.trajectory, ex.initial_state()[0], ex.duration


class numpy_tick:  # noqa: N801 (a context manager read like a phrase)
    """Within the block, new SampledControllers and ClosedLoops use the numpy path
    (BOUNDTRACK_NUMBA=0), not the compiled kernels."""

    def __enter__(self) -> None:
        self.old = os.environ.get("BOUNDTRACK_NUMBA")
        os.environ["BOUNDTRACK_NUMBA"] = "0"

    def __exit__(self, *exc: object) -> None:
        if self.old is None:
            del os.environ["BOUNDTRACK_NUMBA"]
        else:
            os.environ["BOUNDTRACK_NUMBA"] = self.old


# ---------------------------------------------------------------------------------------------
# (a) one controller tick against a bare pinocchio.rnea call


def bench_tick(cfg: dict[str, object]) -> dict[str, object]:
    import pinocchio as pin

    from boundtrack.sim import kernels
    from boundtrack.sim.continuous import ClosedLoop
    from boundtrack.sim.sampled import SampledController

    out: dict[str, object] = {"compiled_kernel": kernels.enabled(), "arms": {}}
    targets = []
    for name in ("direct_drive_2dof", "ur5", "panda"):
        robot, ctrl, traj, q0, T = experiment(name)
        n = robot.nv
        sc = SampledController(ctrl, traj, 1000.0, horizon=T)
        with numpy_tick():
            sc_np = SampledController(ctrl, traj, 1000.0, horizon=T)
        sc_live = SampledController(ctrl, traj, 1000.0)  # no table: evaluates q_d(t) per tick
        q = traj.evaluate(1.234)[0] + 0.01
        _, vd, ad = traj.evaluate(1.234)
        model, data = robot.model, robot.data
        loop = ClosedLoop(ctrl, traj)
        y = np.concatenate((q, np.full(n, 0.05), np.zeros(n)))
        cases: dict[str, Callable[[], object]] = {
            "rnea": lambda m=model, d=data, q=q, v=vd, a=ad: pin.rnea(m, d, q, v, a),
            "tick": lambda sc=sc, q=q: sc.compute(1.234, q),
            "tick_numpy": lambda sc=sc_np, q=q: sc.compute(1.234, q),
            "tick_evaluating_trajectory": lambda sc=sc_live, q=q: sc.compute(1.234, q),
            "continuous_rhs": lambda loop=loop, y=y: loop(1.234, y),
        }
        cmp = side_by_side(cases, baseline="rnea", repeats=int(cfg["micro_repeats"]),
                           target=float(cfg["micro_target"]))
        out["arms"][name] = {"joints": n, **cmp.to_dict()}
        if name != "direct_drive_2dof":
            targets.append(_target(f"tick / rnea, {name}", cmp.ratios["tick"], "<=", 2.0))
    out["targets"] = targets
    return out


# ---------------------------------------------------------------------------------------------
# (e) batched simulation against the same members one by one


def _batch_members(robot: bt.Robot, base: bt.Gains, B: int, q0: np.ndarray,
                   seed: int = 1) -> list:
    """B gain sets (K_p, K_d scaled by 0.5-1.5 per joint) and initial states q0 + (+-0.1 rad)."""
    from boundtrack.sim.batch import BatchMember

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(B):
        g = bt.Gains.for_robot(robot, kp=base.kp * rng.uniform(0.5, 1.5, robot.nv),
                               kd=base.kd * rng.uniform(0.5, 1.5, robot.nv), ke=base.ke,
                               kxi=base.kxi, u=base.u)
        out.append(BatchMember(gains=g, q0=q0 + rng.uniform(-0.1, 0.1, robot.nv)))
    return out


def bench_batch(cfg: dict[str, object]) -> dict[str, object]:
    from boundtrack.sim.batch import simulate_batch
    from boundtrack.sim.sampled import simulate_sampled

    B = int(cfg["batch_size"])
    T = float(cfg["batch_duration"])
    n_alone = int(cfg["batch_alone"])
    out: dict[str, object] = {"members": B, "simulated_seconds": T, "arms": {}}
    targets = []
    for name in ("direct_drive_2dof", "ur5"):
        robot, ctrl, traj, q0, _ = experiment(name)
        members = _batch_members(robot, ctrl.gains, B, q0)
        steps = {}

        def batch(nt: int, members=members, ctrl=ctrl, traj=traj, steps=steps) -> None:
            run = simulate_batch(ctrl, traj, T, members, num_threads=nt, record=False)
            steps["batch"] = run.member_steps

        def alone(members=members, ctrl=ctrl, traj=traj, robot=robot, steps=steps) -> None:
            total = 0
            for m in members[:n_alone]:
                c = bt.make_controller(ctrl.name, robot, m.gains)
                total += simulate_sampled(c, traj, T, q0=m.q0).t.size - 1
            steps["alone"] = total

        cases = {"alone": alone, "batch_1_thread": lambda: batch(1),
                 "batch_2_threads": lambda: batch(2)}
        cmp = side_by_side(cases, baseline="alone", repeats=int(cfg["wall_repeats"]), number=1)
        rate = {
            "alone": steps["alone"] / cmp.times["alone"],
            "batch_1_thread": steps["batch"] / cmp.times["batch_1_thread"],
            "batch_2_threads": steps["batch"] / cmp.times["batch_2_threads"],
        }
        # per member-step, batch over alone, from the side-by-side ratios of wall times
        per_step = {k: cmp.ratios[k] * steps["alone"] / steps["batch"] for k in cmp.ratios}
        speedup = {k: 1.0 / v for k, v in per_step.items()}
        out["arms"][name] = {
            "member_steps_per_second": rate,
            "speedup_vs_one_by_one": speedup,
            "one_by_one_members_timed": n_alone,
            **cmp.to_dict(),
        }
        if name == "direct_drive_2dof":  # the targets are stated for the paper's arm
            best = max(speedup, key=speedup.get)
            targets.append(_target(
                f"batch / one-by-one member-steps/s, 2-DOF (B = {B}, {best.replace('_', ' ')})",
                speedup[best], ">=", 5.0))
            top = max(rate["batch_1_thread"], rate["batch_2_threads"])
            targets.append(_target(f"batch member-steps/s, 2-DOF (B = {B})", top, ">=", 1e6))
    out["targets"] = targets
    return out


# ---------------------------------------------------------------------------------------------
# (e2) the 2-DOF robustness sweep: its members batched (encoders included) against one by one


def bench_sweep(cfg: dict[str, object]) -> dict[str, object]:
    from boundtrack.sweep import load_sweep, member_factory
    from boundtrack.sweep.evaluate import context, evaluate_batch, evaluate_member

    spec = load_sweep(HERE.parent / "examples" / "sweep_robust_2dof.toml")
    members = member_factory(spec).all()[: int(cfg["sweep_members"])]
    context(spec)  # built once, outside both timings
    rows: dict[str, list] = {}

    def batched() -> None:
        rows["batched"] = evaluate_batch(spec, members)

    def alone() -> None:
        rows["alone"] = [evaluate_member(spec, m) for m in members]

    cmp = side_by_side({"alone": alone, "batched": batched}, baseline="alone",
                       repeats=int(cfg["wall_repeats"]), number=1)
    same = all(a == b or (a != a and b != b) for ra, rb in zip(rows["alone"], rows["batched"])
               for a, b in zip(ra.values(), rb.values()))
    speedup = 1.0 / cmp.ratios["batched"]
    return {
        "members": len(members),
        "encoder_members": sum(1 for m in members if m.encoder_counts or m.noise),
        "rows_bit_identical": bool(same),
        **cmp.to_dict(),
        "targets": [_target(f"robustness sweep, batched / one by one ({len(members)} members)",
                            speedup, ">=", 5.0)],
    }


# ---------------------------------------------------------------------------------------------
# (f) boundtrack certify on UR5 and Panda, as a user runs it


def bench_certify(cfg: dict[str, object]) -> dict[str, object]:
    import contextlib
    import io

    from boundtrack.cli import main as cli

    exe = Path(sys.executable).with_name("boundtrack")
    out: dict[str, object] = {"arms": {}}
    targets = []
    for name in ("ur5", "panda"):
        toml = EXAMPLES / f"{name}.toml"
        cmd = [str(exe), "certify", str(toml)]

        def command(cmd=cmd) -> int:
            return subprocess.run(cmd, capture_output=True, check=False).returncode

        def in_process(toml=toml) -> int:
            with contextlib.redirect_stdout(io.StringIO()):
                return cli.main(["certify", str(toml)])

        seconds, status = wall(command, repeats=int(cfg["wall_repeats"]))
        inproc, status2 = wall(in_process, repeats=int(cfg["wall_repeats"]))
        attained, _ = wall(lambda cmd=cmd: subprocess.run(cmd + ["--attained"],
                                                          capture_output=True, check=False),
                           repeats=int(cfg["wall_repeats"]))
        out["arms"][name] = {"command": f"boundtrack certify examples/{name}.toml",
                             "wall_seconds_command": seconds, "exit_status": status,
                             "wall_seconds_in_process": inproc, "exit_status_in_process": status2,
                             "wall_seconds_command_attained": attained}
        targets.append(_target(f"certify wall time, {name} [s]", seconds, "<=", 5.0))
    out["targets"] = targets
    return out


# ---------------------------------------------------------------------------------------------
# (g) the tight certificate against the analytic one, and what its slack buys as gain


def bench_certificate(cfg: dict[str, object]) -> dict[str, object]:
    """Per example: both feedforward bounds with their wall times, each over the best value the
    arm attains (found by the tight search and its local polish); the gains designed on each
    and the RMS error of the designed runs (the experiment's own simulator)."""
    from dataclasses import replace

    from boundtrack.analysis.certificate import bound_feedforward, design_gains
    from boundtrack.analysis.metrics import rms_norm
    from boundtrack.experiment.config import load_experiment

    out: dict[str, object] = {"arms": {}}
    targets = []
    for name in ("paper_2dof", "ur5", "panda"):
        ex = load_experiment(EXAMPLES / f"{name}.toml")
        ctrl = ex.controller()
        args = dict(within_limits=ex.within_limits,
                    coulomb=ctrl.compensate_coulomb)
        t0 = time.perf_counter()
        analytic = bound_feedforward(ex.robot, ex.trajectory, ex.duration, **args)
        t_analytic = time.perf_counter() - t0
        t0 = time.perf_counter()
        tight = bound_feedforward(ex.robot, ex.trajectory, ex.duration, method="tight", **args)
        t_tight = time.perf_counter() - t0
        best = tight.tight.attained
        row: dict[str, object] = {
            "region": tight.tight.region, "joints": ex.robot.joint_names,
            "attained": best, "where_q": tight.tight.where_q, "where_t": tight.tight.where_t,
            "analytic_bound": analytic.value, "analytic_seconds": t_analytic,
            "analytic_ratio": analytic.value / best,
            "tight_search_bound": tight.tight.bound, "tight_bound": tight.value,
            "tight_seconds": t_tight, "tight_ratio": tight.value / best,
            "tight_converged": tight.tight.converged, "tight_boxes": tight.tight.boxes,
        }
        margin = ex.margin or 0.05
        runs = {}
        for label, fw in (("analytic", analytic), ("tight", tight)):
            gains = design_gains(ctrl, ex.trajectory, ex.duration, margin=margin,
                                 within_limits=ex.within_limits, feedforward=fw)
            run = replace(ex, gains=gains).run()
            runs[label] = {"kp": gains.kp, "kd": gains.kd, "rms_norm_rad": rms_norm(run)}
        row["designed"] = runs
        row["designed_margin"] = margin
        row["kp_ratio_tight_over_analytic"] = runs["tight"]["kp"] / runs["analytic"]["kp"]
        row["rms_ratio_tight_over_analytic"] = (runs["tight"]["rms_norm_rad"]
                                                / runs["analytic"]["rms_norm_rad"])
        out["arms"][name] = row
        label = {"paper_2dof": "2-DOF arm", "ur5": "UR5", "panda": "Panda"}[name]
        targets += [
            _target(f"tight certificate, {label}: worst bound / attained", float(
                np.max(tight.value / best)), "<=", 1.10),
            _target(f"tight certificate, {label}: wall time [s]", t_tight, "<=", 60.0),
        ]
        if name != "paper_2dof":
            ratio = float(row["rms_ratio_tight_over_analytic"])
            targets.append(_target(f"designed on the tight bound, {label}: RMS / RMS designed "
                                   "on the analytic one", ratio, "<=", 1.0))
        print(f"  {name}: analytic {t_analytic:.2f} s, worst ratio "
              f"{np.max(analytic.value / best):.3f}; tight {t_tight:.1f} s, worst ratio "
              f"{np.max(tight.value / best):.3f}; RMS designed tight/analytic "
              f"{row['rms_ratio_tight_over_analytic']:.3f}", flush=True)
    out["targets"] = targets
    return out


# ---------------------------------------------------------------------------------------------
# table, targets, main


def _target(name: str, measured: float, op: str, limit: float) -> dict[str, object]:
    met = measured <= limit if op == "<=" else measured >= limit
    return {"name": name, "measured": measured, "op": op, "target": limit, "met": bool(met)}


BENCHES: dict[str, Callable[[dict[str, object]], dict[str, object]]] = {
    "tick": bench_tick,
    "throughput": bench_throughput,
    "reproduce": bench_reproduce,
    "startup": bench_startup,
    "chains": bench_chains,
    "batch": bench_batch,
    "sweep": bench_sweep,
    "certify": bench_certify,
    "certificate": bench_certificate,
}

CONFIGS = {
    "full": dict(repeats=7, micro_repeats=41, micro_target=0.004, wall_repeats=3,
                 throughput_duration=10.0, chain_sizes=[2, 3, 4, 6, 8, 12, 16, 20, 25, 30],
                 batch_size=1000, batch_duration=0.5, batch_alone=20, sweep_members=48,
                 startup_repeats=9, first_run_repeats=3),
    "quick": dict(repeats=3, micro_repeats=9, micro_target=0.004, wall_repeats=1,
                  throughput_duration=2.0, chain_sizes=[2, 6, 12, 30], batch_size=200,
                  batch_duration=0.2, batch_alone=5, sweep_members=12,
                  startup_repeats=2, first_run_repeats=1),
}


def _fmt(x: float) -> str:
    if x == 0 or 1e-3 <= abs(x) < 1e5:
        return f"{x:.4g}"
    return f"{x:.3e}"


def print_table(results: dict[str, object]) -> None:
    rows = [t for sec in results["sections"].values() for t in sec.get("targets", [])]
    width = max([len(r["name"]) for r in rows] + [10])
    print()
    print(f"{'figure':<{width}}  {'measured':>12}  {'target':>12}  met")
    print("-" * (width + 34))
    for r in rows:
        print(f"{r['name']:<{width}}  {_fmt(r['measured']):>12}  "
              f"{r['op'] + ' ' + _fmt(r['target']):>12}  {'yes' if r['met'] else 'NO'}")


def markdown_table(results: dict[str, object]) -> str:
    """The targets as a Markdown table (the README's Performance table)."""
    lines = ["| figure | measured | target | met |", "|---|---|---|---|"]
    for sec in results["sections"].values():
        for r in sec.get("targets", []):
            op = "≤" if r["op"] == "<=" else "≥"
            lines.append(f"| {r['name']} | {_fmt(r['measured'])} | {op} {_fmt(r['target'])} | "
                         f"{'yes' if r['met'] else '**no**'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, smaller batches")
    ap.add_argument("--only", default=",".join(SECTIONS),
                    help=f"comma-separated sections (default all: {','.join(SECTIONS)})")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT,
                    help=f"JSON file to write (default {DEFAULT_OUT})")
    ap.add_argument("--update", action="store_true",
                    help="also rewrite the committed record benchmarks/results.json (from which "
                    "the README's Performance table is printed)")
    ap.add_argument("--markdown", type=Path, default=None, metavar="RESULTS_JSON",
                    help="print the targets of an existing results file as a Markdown table "
                    "and exit (measures nothing)")
    args = ap.parse_args(argv)
    if args.markdown is not None:
        print(markdown_table(json.loads(args.markdown.read_text())))
        return 0
    wanted = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = [s for s in wanted if s not in SECTIONS]
    if unknown:
        ap.error(f"unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    cfg = CONFIGS["quick" if args.quick else "full"]
    results: dict[str, object] = {
        "date_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "config": "quick" if args.quick else "full",
        "machine": machine(),
        "sections": {},
    }
    for name in wanted:
        if name not in BENCHES:
            continue
        t0 = time.perf_counter()
        print(f"[{name}] ...", flush=True)
        results["sections"][name] = BENCHES[name](cfg)
        print(f"[{name}] done in {time.perf_counter() - t0:.1f} s", flush=True)
    results["machine"]["load_average_at_end"] = list(os.getloadavg())
    print_table(results)
    from boundtrack._io import write_text_atomic

    text = json.dumps(results, indent=2, default=_json_default) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, text)
    print(f"\nwrote {args.out}")
    if args.update and args.out.resolve() != TRACKED:
        write_text_atomic(TRACKED, text)
        print(f"wrote {TRACKED} (--update)")
    return 0


def _json_default(x: object) -> object:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON-serializable: {type(x).__name__}")


if __name__ == "__main__":
    raise SystemExit(main())
