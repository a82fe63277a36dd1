"""The README's recipes, run as written.

- Designing gains from a file of one's own: ``track --robot ur5 --write-config my.toml`` then
  ``certify my.toml --design ...``, as the "Any arm" block lists them.
- The Dask recipe: a scheduler and a worker started with the README's commands (ports moved to
  free ones), a tiny sweep sent to them with the README's sweep command (its sweep file and folder
  moved to the test's), and every listening socket of the cluster's processes (scheduler, worker,
  nanny) checked with psutil to be on the loopback interface.
- The Python ``run_sweep`` block, saved as a script and run with ``python`` (its sweep file
  swapped for a tiny one): the local workers it spawns import the script again.
"""

from __future__ import annotations

import ipaddress
import os
import shlex
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed", reason="the Dask recipe needs the sweep extra")
psutil = pytest.importorskip("psutil")

ROOT = Path(__file__).resolve().parent.parent

TINY = """
[sweep]
name = "tiny_dask"
samples = 2
seed = 5
batch_size = 2

[setup]
robot = { name = "direct_drive_2dof" }
duration = 0.3

[base]
kp = [4.5, 4.0]
kd = [1.5, 0.5]
kxi = "ke"

[base.liu_zhu]
ke = [3.0, 2.0]

[grid]
controller = ["liu_zhu", "msc"]

[random]
mass_error = { uniform = [-0.1, 0.1] }
"""


def _bash_block(after: str) -> str:
    """The first bash block of the README after the text ``after``."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    return readme.split(after, 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]


def _design_recipe() -> tuple[list[str], list[str]]:
    """(the command that writes the experiment file, the ``certify --design`` that reads it)."""
    lines = [shlex.split(line, comments=True) for line in
             _bash_block("## Any arm: track and certify").splitlines()]
    design = next(w for w in lines if w[:2] == ["boundtrack", "certify"] and "--design" in w)
    made = [w for w in lines if "--write-config" in w
            and w[w.index("--write-config") + 1] == design[2]]
    assert made, f"nothing in the README's block writes {design[2]}, which --design reads"
    assert lines.index(made[0]) < lines.index(design)  # made before it is used
    return made[0], design


def test_design_recipe_reads_a_file_the_readme_writes_first() -> None:
    make, design = _design_recipe()
    assert make[:2] == ["boundtrack", "track"] and "--robot" in make


@pytest.mark.slow
def test_design_recipe_runs_as_written(tmp_path: Path) -> None:
    make, design = _design_recipe()
    source = design[2]
    bindir = Path(sys.executable).parent
    for words in (make, design):
        done = subprocess.run([str(bindir / words[0]), *words[1:]], cwd=tmp_path,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, (words, done.stderr)
    from boundtrack.experiment.config import load_experiment

    designed = load_experiment(tmp_path / design[design.index("--out") + 1])
    made = load_experiment(tmp_path / source)
    assert designed.robot.name == made.robot.name == "ur5"
    assert not (designed.gains.kp == made.gains.kp).all()  # the design changed the gains


def _recipe() -> list[list[str]]:
    """The README's cluster recipe: its commands (continuation lines joined, ``&`` and comments
    dropped), from the bash block under "Where it runs"."""
    block = _bash_block("**Where it runs.**")
    commands = []
    for line in block.replace("\\\n", " ").splitlines():
        words = shlex.split(line, comments=True)
        if words and words[-1] == "&":
            words = words[:-1]
        if words:
            commands.append(words)
    return commands


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listeners(procs: list[psutil.Process]) -> list[tuple[int, str, int]]:
    """(pid, address, port) of every listening TCP socket of ``procs``."""
    found = []
    for p in procs:
        try:
            conns = p.net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        found += [(p.pid, c.laddr.ip, c.laddr.port) for c in conns
                  if c.status == psutil.CONN_LISTEN]
    return found


def test_recipe_commands_bind_loopback_only() -> None:
    """What the README says, read without running it: each address option names 127.0.0.1."""
    commands = _recipe()
    assert [c[:2] for c in commands] == [["dask", "scheduler"], ["dask", "worker"],
                                         ["boundtrack", "sweep"]]
    scheduler, worker, sweep = commands
    opt = {c[1]: dict(zip(c[2:], c[3:])) for c in (scheduler, worker)}
    assert opt["scheduler"]["--host"] == "127.0.0.1"
    assert opt["scheduler"]["--dashboard-address"].startswith("127.0.0.1:")
    # a worker serves HTTP on 0.0.0.0 even with --no-dashboard: only an address keeps it in
    assert opt["worker"]["--host"] == "127.0.0.1"
    assert opt["worker"]["--dashboard-address"].startswith("127.0.0.1:")
    # the sweep writes to a folder of its own, not the default one a local run has filled
    out = sweep[sweep.index("--out") + 1]
    name = "robust_2dof"  # [sweep] name of examples/sweep_robust_2dof.toml
    assert sweep[2] == "examples/sweep_robust_2dof.toml"
    assert Path(out) != Path("results/sweeps") / name


@pytest.mark.slow
def test_recipe_runs_a_sweep_on_dask_with_every_listener_on_loopback(tmp_path: Path) -> None:
    scheduler_cmd, worker_cmd, sweep_cmd = _recipe()
    port, dash = _free_port(), _free_port()
    ports = {"8786": str(port), "8787": str(dash)}

    def moved(words: list[str]) -> list[str]:
        out = []
        for w in words:
            for old, new in ports.items():
                w = w.replace(old, new)
            out.append(w)
        return out

    bindir = Path(sys.executable).parent
    sweep_file = tmp_path / "tiny.toml"
    sweep_file.write_text(textwrap.dedent(TINY), encoding="utf-8")
    out = tmp_path / "dask_out"
    sweep = moved(sweep_cmd)
    sweep[2] = str(sweep_file)
    sweep[sweep.index("--out") + 1] = str(out)
    logs = {name: open(tmp_path / f"{name}.log", "w") for name in ("scheduler", "worker")}
    started: list[subprocess.Popen] = []
    try:
        for name, cmd in (("scheduler", scheduler_cmd), ("worker", worker_cmd)):
            cmd = moved(cmd)
            started.append(subprocess.Popen(
                [str(bindir / cmd[0]), *cmd[1:]], stdout=logs[name], stderr=subprocess.STDOUT,
                start_new_session=True, cwd=tmp_path))
            if name == "scheduler":
                deadline = time.monotonic() + 60
                while True:  # the scheduler is up when its port answers
                    try:
                        socket.create_connection(("127.0.0.1", port), timeout=1).close()
                        break
                    except OSError:
                        assert time.monotonic() < deadline, (tmp_path / "scheduler.log").read_text()
                        time.sleep(0.2)
        from distributed import Client

        with Client(f"tcp://127.0.0.1:{port}", timeout=30) as client:
            client.wait_for_workers(1, timeout=60)
        done = subprocess.run([str(bindir / sweep[0]), *sweep[1:], "--no-progress"],
                              capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        assert (out / "results.parquet").is_file()  # computed, in the recipe's own folder
        import pandas as pd

        table = pd.read_parquet(out / "results.parquet")
        assert len(table) == 4 and table["ok"].all()

        tree = []
        for p in started:
            proc = psutil.Process(p.pid)
            tree += [proc, *proc.children(recursive=True)]
        listening = _listeners(tree)
        assert len(tree) >= 3  # scheduler, nanny, worker
        assert any(p == port for _, _, p in listening)  # the scheduler's port
        assert any(p == dash for _, _, p in listening)  # its dashboard, where the README says
        outside = [(pid, ip, p) for pid, ip, p in listening
                   if not ipaddress.ip_address(ip.split("%")[0]).is_loopback]
        assert outside == [], f"listening beyond the loopback interface: {outside}"
    finally:
        for p in started:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in started:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for f in logs.values():
            f.close()


def _python_block(after: str) -> str:
    """The first Python block of the README after the text ``after``."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    return readme.split(after, 1)[1].split("```python\n", 1)[1].split("```", 1)[0]


def test_the_python_sweep_block_runs_as_a_script(tmp_path: Path) -> None:
    """The README's ``run_sweep`` block saved as a script and run with ``python``: its local
    workers are spawned processes that import the script again (its sweep file swapped for a
    tiny one in the test's folder)."""
    block = _python_block("A progress bar shows the members done and the time left.")
    assert '"examples/sweep_robust_2dof.toml"' in block
    (tmp_path / "tiny.toml").write_text(textwrap.dedent(TINY), encoding="utf-8")
    script = block.replace('"examples/sweep_robust_2dof.toml"', '"tiny.toml"')
    line = next(x for x in block.splitlines() if "run_sweep(" in x)
    indent = line[: len(line) - len(line.lstrip())]
    script += f"{indent}assert len(result.table) == 4 and result.table['ok'].all()\n"
    (tmp_path / "recipe.py").write_text(script, encoding="utf-8")
    done = subprocess.run([sys.executable, "recipe.py"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "results/sweeps/robust_2dof/results.parquet").is_file()
