"""The paper's study: Table 2 within tolerance, converged, and the CLI end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.cli import main as cli
from boundtrack.paper import study as paper
from boundtrack.paper.study import PAPER_TABLE2


@pytest.fixture(scope="module")
def rows():
    return {c: paper.table2_row(paper.run_paper(c)) for c in paper.CONTROLLERS}


@pytest.mark.parametrize(
    "controller,cols",
    [
        ("liu_zhu", ("rms_1", "rms_2", "rms_norm")),
        ("msc", ("rms_1", "rms_2", "rms_norm")),
        ("loria_ortega", ("rms_1",)),
    ],
)
def test_rms_within_3_percent_of_table2(rows, controller, cols):
    for col in cols:
        ref = PAPER_TABLE2[controller][col]
        assert abs(rows[controller][col] - ref) / ref < 0.03, (
            controller,
            col,
            rows[controller][col],
        )


def test_peak_torques(rows):
    for c in ("liu_zhu", "msc"):
        assert rows[c]["peak_tau_1"] < 120 and rows[c]["peak_tau_2"] < 20
        assert abs(rows[c]["peak_tau_1"] - 80) < 5 and abs(rows[c]["peak_tau_2"] - 5) < 1
    # L-O's unbounded transient on joint 2 breaks tau_2M, about 45 N.m
    assert 40 < rows["loria_ortega"]["peak_tau_2"] < 50


def test_converged_tighter_tolerance_changes_rms_by_less_than_0_1_percent(rows):
    tight = bt.Tolerances(rtol=1e-11, atol=1e-13)
    for c in paper.CONTROLLERS:
        r2 = paper.table2_row(paper.run_paper(c, tolerances=tight))
        for col in ("rms_1", "rms_2", "rms_norm"):
            assert abs(r2[col] - rows[c][col]) / rows[c][col] < 1e-3


def test_lsoda_in_one_call_and_stepped_from_python_are_one_integration(monkeypatch):
    """A run is integrated by ODEPACK's own loop, and stepped from Python only where it may
    stop: the two are the same LSODA at the same tolerances, so they agree within them."""
    from boundtrack.sim import continuous

    whole = paper.run_paper("msc")
    monkeypatch.setattr(continuous, "_integrate_whole", lambda *args: None)
    stepped = paper.run_paper("msc")
    assert stepped.t.shape == whole.t.shape
    np.testing.assert_allclose(whole.q, stepped.q, rtol=0, atol=2e-8)  # [rad], 7e-9 measured
    np.testing.assert_allclose(bt.metrics.rms(whole), bt.metrics.rms(stepped), rtol=1e-7)
    steps = whole.metadata["integrator_steps"], stepped.metadata["integrator_steps"]
    assert 0.8 < steps[0] / steps[1] < 1.25  # the same method: as many steps, give or take


def test_cli_end_to_end_short_horizon(tmp_path, capsys):
    out = tmp_path / "paper"
    assert cli.main(["reproduce", "--out", str(out), "--duration", "0.5", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "rms_norm" in printed and "boundtrack / paper" in printed
    csv = (out / "table2.csv").read_text().splitlines()
    assert csv[0] == (
        "controller,adjust_1,adjust_2,overshoot_1,overshoot_2,rms_1,rms_2,"
        "rms_norm,peak_tau_1,peak_tau_2"
    )
    assert [line.split(",")[0] for line in csv[1:]] == ["liu_zhu", "msc", "loria_ortega"]
    md = (out / "table2.md").read_text()
    assert "| liu_zhu | rms_1 [deg] |" in md
    for k in range(1, 6):
        png = out / f"fig{k}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for c in paper.CONTROLLERS:
        run = bt.load_run(out / "runs" / f"{c}.npz")
        assert run.t[-1] == pytest.approx(0.5)
        assert run.metadata["controller"]["name"] == c
        assert run.metadata["robot"] == "direct_drive_2dof"
        assert run.metadata["boundtrack_version"] == bt.__version__
        assert "trajectory" in run.metadata and "gains" in run.metadata["controller"]
        json.dumps(run.metadata)
        np.testing.assert_allclose(run.e, run.q_des - run.q, atol=1e-15)
    assert not list(out.rglob(".*"))  # no temporary files left behind


def test_cli_rejects_bad_duration(tmp_path, capsys):
    assert cli.main(["reproduce", "--out", str(tmp_path), "--duration", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--duration" in err and "Traceback" not in err


def _imported_after(code: str) -> set[str]:
    """The heavy dependencies in sys.modules after running ``code`` in a fresh interpreter."""
    heavy = ("scipy", "scipy.integrate", "pinocchio", "matplotlib", "matplotlib.pyplot", "numba",
             "pandas")
    probe = f"{code}\nimport sys\nprint(' '.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=300).stdout
    return set(out.split())


def test_import_boundtrack_loads_the_library_on_first_use():
    assert _imported_after("import boundtrack") == set()
    names = _imported_after("import boundtrack as bt\nfrom boundtrack import simulate\n"
                            "assert all(getattr(bt, n) is not None for n in bt.__all__)\n"
                            "assert bt.metrics.rms and bt.sim.continuous and simulate")
    # pinocchio loads with the library; scipy.integrate does not (a run calls ODEPACK alone)
    assert "pinocchio" in names and "scipy.integrate" not in names


def test_reproduce_draws_without_pyplot(tmp_path):
    # in-process (as where no fork is used): matplotlib without pyplot
    names = _imported_after(
        "import boundtrack.paper.background as bg\n"
        "bg.available = lambda: False\n"
        "from boundtrack.cli.main import main\n"
        f"assert main(['reproduce', '--out', {str(tmp_path / 'a')!r}, '--duration', '0.05', "
        "'--no-progress']) == 0")
    assert "matplotlib" in names and "matplotlib.pyplot" not in names
    # drawn in the forked process: the command's own process imports no matplotlib at all
    names = _imported_after(
        "import boundtrack.paper.background as bg\n"
        "assert bg.available()\n"
        "from boundtrack.cli.main import main\n"
        f"assert main(['reproduce', '--out', {str(tmp_path / 'b')!r}, '--duration', '0.05', "
        "'--no-progress']) == 0")
    assert "matplotlib" not in names and "scipy.integrate" not in names


@pytest.fixture(scope="module")
def short_study():
    return paper.run_study(duration=0.3)


def test_figures_drawn_in_the_background_are_those_drawn_in_process(short_study):
    from boundtrack.paper import background, figures

    runs = figures.study_runs(short_study)
    here = dict(figures.render_figures(runs.items()))
    assert list(here) == list(figures.FIGURE_RUNS)  # fig1 first, fig2 when its runs are in
    drawing = background.FigureProcess()
    try:
        for key, run in runs.items():
            drawing.send(key, run)
        assert drawing.pngs() == here
    finally:
        drawing.close()


def test_without_a_second_process_the_first_draws_every_figure(short_study, monkeypatch):
    from boundtrack.paper import background, figures

    def no_fork() -> int:
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(background, "_fork", no_fork)  # before the fork: the process inherits it
    runs = figures.study_runs(short_study)
    drawing = background.FigureProcess()
    try:
        for key, run in runs.items():
            drawing.send(key, run)
        assert drawing.pngs() == dict(figures.render_figures(runs.items()))
    finally:
        drawing.close()


def test_figures_wait_for_the_runs_they_show(short_study):
    from boundtrack.paper import figures

    runs = figures.study_runs(short_study)
    drawn = []

    def arrivals():
        for key, run in runs.items():
            drawn.append(("run", key))
            yield key, run

    for name, _ in figures.render_figures(arrivals()):
        drawn.append(("fig", name))
    for name, keys in figures.FIGURE_RUNS.items():
        at = drawn.index(("fig", name))
        assert all(drawn.index(("run", k)) < at for k in keys), (name, drawn)
    assert drawn[0] == ("fig", "fig1")
    with pytest.raises(ValueError, match="without"):
        list(figures.render_figures(iter([("liu_zhu", runs["liu_zhu"])])))


def test_a_drawing_failure_in_the_background_is_raised(short_study, monkeypatch):
    from boundtrack.paper import background, figures

    def broken(run):  # noqa: ANN001, ANN202
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(figures, "fig3", broken)  # before the fork: the process inherits it
    drawing = background.FigureProcess()
    try:
        for key, run in figures.study_runs(short_study).items():
            drawing.send(key, run)
        with pytest.raises(RuntimeError, match="drawing the figures failed: .*No space"):
            drawing.pngs()  # not an OSError: the disk is not at fault
        with pytest.raises(RuntimeError):
            drawing.pngs()  # the same, again
    finally:
        drawing.close()
    assert drawing._process.exitcode is not None  # ended, not left behind


def test_a_study_that_stops_ends_the_drawing(short_study):
    from boundtrack.paper import background

    drawing = background.FigureProcess()
    drawing.send("liu_zhu", short_study.runs["liu_zhu"])
    drawing.close()  # as when a run fails or Ctrl-C: no figures wanted
    assert drawing._process.exitcode is not None


def test_a_drawing_process_that_died_is_reported_not_a_broken_pipe(short_study):
    from boundtrack.paper import background

    drawing = background.FigureProcess()
    try:
        drawing._process.kill()
        drawing._process.join()
        for key, run in short_study.runs.items():
            drawing.send(key, run)  # to nobody: no BrokenPipeError (exit 141, silently)
        with pytest.raises(RuntimeError, match="ended without them"):
            drawing.pngs()
    finally:
        drawing.close()


def test_sending_runs_does_not_wait_for_the_drawing(monkeypatch):
    import time

    from boundtrack.paper import background, figures

    runs = figures.study_runs(paper.run_study(duration=3.0))  # ~0.4 MB each: more than a
    drawn = figures.fig1  # socket's buffer holds, all together

    def slow():  # noqa: ANN202
        time.sleep(3.0)  # the first figure, drawn while every run is sent
        return drawn()

    monkeypatch.setattr(figures, "fig1", slow)  # before the fork: the process inherits it
    drawing = background.FigureProcess()
    try:
        start = time.perf_counter()
        for key, run in runs.items():
            drawing.send(key, run)
        assert time.perf_counter() - start < 1.5
        assert set(drawing.pngs()) == set(figures.FIGURE_RUNS)
    finally:
        drawing.close()


def test_an_adjusting_time_the_run_does_not_reach_is_a_word_and_differs():
    """A run shorter than its settling (reproduce --duration 3) has no adjusting time: the
    tables say "never", as the metrics tables do, not "nan", and table2.md flags it against
    the paper's figure; the CSV keeps NaN for machines."""
    from boundtrack.paper.study import COLUMNS
    from boundtrack.paper.table2 import side_by_side, table2_csv, table2_markdown

    row = {c: 1.0 for c, _ in COLUMNS} | {"adjust_1": 4.4, "adjust_2": float("nan"),
                                          "peak_tau_2": float("nan")}
    md = table2_markdown({"liu_zhu": row}, 3.0)
    assert "| liu_zhu | peak_tau_2 [N.m] | — |" in md  # another missing figure: a dash
    assert "| liu_zhu | adjust_2 [s] | never | 1.6 | — | **differs** |" in md
    assert "| liu_zhu | adjust_1 [s] | 4.400 | 4.4 | +0.0% |  |" in md
    assert "('never': not within T" in md and "nan" not in md
    assert "never / 1.6" in side_by_side({"liu_zhu": row})
    assert table2_csv({"liu_zhu": row}).splitlines()[1].startswith("liu_zhu,4.400,nan,")
