"""Progress: a bar on a terminal, plain lines (no carriage returns) in pipes and logs."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

from boundtrack._progress import Lines, progress_bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_off_a_terminal_a_bar_on_one() -> None:
    log = io.StringIO()
    bar = progress_bar(10.0, "simulated s", desc="ur5", file=log)
    assert isinstance(bar, Lines)
    bar.update(4.0)
    bar.set_description("msc")
    bar.update(6.0)
    bar.close()
    bar.close()  # once only
    lines = log.getvalue().splitlines()
    assert lines[0] == "ur5: started: 10 simulated s"
    assert lines[1] == "msc: at 4 simulated s of 10 simulated s"
    assert lines[2].startswith("msc: finished in ") and lines[2].endswith(" s")
    assert len(lines) == 3 and "\r" not in log.getvalue()
    term = _Terminal()
    bar = progress_bar(10.0, "simulated s", file=term)
    assert not isinstance(bar, Lines)
    bar.update(5.0)
    bar.close()
    assert "\r" in term.getvalue()
    quiet = io.StringIO()
    progress_bar(10.0, "s", file=quiet, disable=True).close()
    assert quiet.getvalue() == ""


def test_a_log_says_stopped_when_ctrl_c_ends_the_work() -> None:
    """Closed while Ctrl-C goes up (a sweep's `finally`), the last line says where the work
    stopped, not that it finished."""
    log = io.StringIO()
    bar = progress_bar(800, "members", desc="sweep", file=log)
    bar.update(22)
    try:
        try:
            raise KeyboardInterrupt
        finally:
            bar.close()
    except KeyboardInterrupt:
        pass
    last = log.getvalue().splitlines()[-1]
    assert last.startswith("sweep: stopped at 22 members of 800 members after "), last
    assert "finished" not in log.getvalue()


def test_track_in_a_pipe_prints_lines_not_a_bar(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("boundtrack")
    proc = subprocess.run([str(exe), "track", "--robot", "direct_drive_2dof", "--duration",
                           "0.2", "--out", str(tmp_path / "run.npz")], capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr
    assert "direct_drive_2dof: started: 0.2 simulated s" in proc.stderr
    assert "direct_drive_2dof: finished in " in proc.stderr


def test_a_continuous_run_stepped_again_never_moves_its_progress_back() -> None:
    """A run that diverges is integrated in one ODEPACK call first, then stepped again from
    t = 0 to find where it stops: its progress keeps rising to the time of the failure."""
    import numpy as np
    import pytest

    import boundtrack as bt

    robot = bt.load_robot("direct_drive_2dof")
    robot.friction = np.array([-5.0, -0.5])  # [N.m.s/rad] energy pumped in: diverges at ~4.8 s
    gains = bt.Gains.for_robot(robot, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2])
    seen: list[float] = []
    with pytest.raises(bt.SimulationError) as info:
        bt.simulate(bt.make_controller("liu_zhu", robot, gains), bt.paper_trajectory(), 10.0,
                    progress=seen.append)
    assert 1.0 < info.value.time < 10.0  # late in the run: the whole-run try got far
    assert np.all(np.diff(seen) > 0)
    assert info.value.time - 0.1 < seen[-1] <= info.value.time + 0.01  # [s] up to the failure
