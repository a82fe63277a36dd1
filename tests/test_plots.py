"""Figures of runs (boundtrack.plots, ``boundtrack plot``, ``track --plot``): the files written,
the units in the axis labels, and the levels drawn (tau_M, the settling band, xi(0)) against
the arms' known figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack._plotting import pyplot
from boundtrack.cli.main import main
from boundtrack.cli.plot import figure_stem, run_labels
from boundtrack.plots import FIGURES, run_figures, save_run_figures

DATA = Path(__file__).parent / "data"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    pyplot().close("all")


def _paper_run(arm2: bt.Robot, gains: bt.Gains, controller: str = "liu_zhu") -> bt.Run:
    """0.2 s of the paper's setting, sampled at 1 kHz: q(0) = 0, so e(0) = (5, 10) deg."""
    ctrl = bt.make_controller(controller, arm2, gains)
    return bt.simulate_sampled(ctrl, bt.paper_trajectory(), 0.2, q0=np.zeros(2), v0=np.zeros(2))


def _ylabels(fig) -> list[str]:  # noqa: ANN001
    return [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]


def _levels(ax, style: str) -> set[float]:  # noqa: ANN001
    """The y values of the horizontal lines drawn in ``style`` (axhline: constant ydata)."""
    return {float(ln.get_ydata()[0]) for ln in ax.lines
            if ln.get_linestyle() == style and len(set(ln.get_ydata())) == 1}


def _assert_pngs(folder: Path, stem: str) -> None:
    for name in FIGURES:
        f = folder / f"{stem}_{name}.png"
        assert f.is_file(), f
        assert f.stat().st_size > 1000 and f.read_bytes()[:8] == PNG


def test_plot_of_a_two_dof_run_writes_figures_in_its_units(tmp_path, arm2, paper_gains, capsys):
    path = _paper_run(arm2, paper_gains).save(tmp_path / "paper.npz")
    assert main(["plot", str(path), "--out", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    _assert_pngs(tmp_path / "fig", "paper")
    assert all(f"paper_{name}.png" in out for name in FIGURES)

    figs = run_figures([bt.load_run(path)])
    assert list(figs) == list(FIGURES)
    assert _ylabels(figs["error"]) == ["$e_{1}$ [rad]", "$e_{2}$ [rad]"]
    assert _ylabels(figs["tracking"]) == ["$q_{1}$, $q_{d,1}$ [rad]", "$e_{1}$ [rad]",
                                          "$q_{2}$, $q_{d,2}$ [rad]", "$e_{2}$ [rad]"]
    assert _ylabels(figs["torque"]) == [r"$\tau_{1}$ [N.m]", r"$\tau_{2}$ [N.m]"]
    assert _ylabels(figs["filter"]) == [r"$\xi_{1}$, $\dot e_{1}$ [rad/s]",
                                        r"$\xi_{2}$, $\dot e_{2}$ [rad/s]"]
    for fig in figs.values():
        assert fig.axes[-1].get_xlabel() == "t [s]"

    # +-tau_M at the URDF's 120 N.m and 20 N.m; the run records no certified bound
    torque = figs["torque"].axes
    assert _levels(torque[0], ":") == {120.0, -120.0}
    assert _levels(torque[1], ":") == {20.0, -20.0}
    assert "no certified bound recorded" in torque[0].get_title(loc="left")
    # the error axis is linear inside the +-0.02 deg band
    for ax in figs["error"].axes:
        assert ax.get_yscale() == "symlog"
        assert ax.yaxis.get_transform().linthresh == pytest.approx(np.deg2rad(0.02))
    # with r(0) = 0, xi(0) = U e(0) = 500/s x 10 deg = 87.3 rad/s on joint 2, beyond the scale
    title = figs["filter"].axes[1].get_title(loc="left")
    assert f"peaks at {500 * np.deg2rad(10.0):.3g} rad/s at t = 0 s (off scale)" in title
    assert figs["filter"].axes[1].get_ylim()[1] < 500 * np.deg2rad(10.0)


def test_plot_of_a_ur5_run_lays_the_six_joints_in_a_grid(tmp_path, capsys):
    ex = bt.default_experiment(bt.load_robot("ur5"), duration=0.2)
    assert ex.mode == "sampled"
    path = ex.run().save(tmp_path / "ur5.npz")
    assert main(["plot", str(path)]) == 0  # default: next to the run
    assert f"wrote 4 figures to {tmp_path}/" in capsys.readouterr().out
    _assert_pngs(tmp_path, "ur5")

    figs = run_figures([bt.load_run(path)])
    assert _ylabels(figs["error"]) == [f"$e_{{{i}}}$ [rad]" for i in range(1, 7)]
    assert _ylabels(figs["torque"]) == [rf"$\tau_{{{i}}}$ [N.m]" for i in range(1, 7)]
    assert all(lab.endswith("[rad/s]") for lab in _ylabels(figs["filter"]))
    # two columns of three panels, not six stacked ones
    axes = figs["error"].axes
    assert len({round(ax.get_position().x0, 3) for ax in axes}) == 2
    assert len({round(ax.get_position().y0, 3) for ax in axes}) == 3
    # the UR5's effort limits: 150 N.m on the first three joints, 28 N.m on the wrists
    for ax, lim in zip(figs["torque"].axes, (150, 150, 150, 28, 28, 28)):
        assert _levels(ax, ":") == {float(lim), -float(lim)}


def test_track_plot_writes_the_figures_next_to_the_run_with_the_bound(tmp_path, capsys):
    out = tmp_path / "runs" / "scara.npz"
    status = main(["track", "--robot", str(DATA / "scara.urdf"), "--duration", "0.2",
                   "--no-progress", "--plot", "--out", str(out)])
    assert status == 0
    printed = capsys.readouterr().out
    assert f"figures written to {out.parent}/: scara_error.png" in printed
    _assert_pngs(out.parent, "scara")

    run = bt.load_run(out)
    ex = bt.default_experiment(bt.load_urdf(DATA / "scara.urdf"), duration=0.2)
    cert = bt.certify(ex.controller(), ex.trajectory, 0.2)
    np.testing.assert_allclose(run.metadata["certified_bound"], [j.bound for j in cert.joints])
    figs = run_figures([run])
    # the quill is prismatic: metres, newtons, metres per second
    assert _ylabels(figs["error"]) == ["$e_{1}$ [rad]", "$e_{2}$ [rad]", "$e_{3}$ [m]"]
    assert _ylabels(figs["torque"])[2] == r"$\tau_{3}$ [N]"
    assert _ylabels(figs["filter"])[2] == r"$\xi_{3}$, $\dot e_{3}$ [m/s]"
    quill = figs["torque"].axes[2]
    assert _levels(quill, "-.") == {cert.joints[2].bound, -cert.joints[2].bound}
    assert _levels(quill, ":") == {100.0, -100.0}  # scara.urdf: <limit effort="100"/>
    assert r"$\tau_{3M}$ = 100 N" in quill.get_title(loc="left")
    # the prismatic band is 0.1 mm
    assert figs["error"].axes[2].yaxis.get_transform().linthresh == pytest.approx(1e-4)


def test_several_runs_share_the_panels(arm2, paper_gains):
    a = _paper_run(arm2, paper_gains, "liu_zhu")
    b = _paper_run(arm2, bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[1.5, 0.5], u=500), "msc")
    figs = run_figures([a, b], ["liu_zhu", "msc"])
    n = a.t.size
    for ax in figs["torque"].axes:
        data = [ln for ln in ax.lines if len(ln.get_xdata()) == n]
        assert len(data) == 2
        assert data[0].get_linewidth() > data[1].get_linewidth()  # the first stays visible
    legend = [t.get_text() for t in figs["error"].legends[0].get_texts()]
    assert legend[:2] == ["liu_zhu", "msc"]
    # the files of a comparison are named after the runs, the legend after their files
    paths = [Path("out/liu_zhu.npz"), Path("out/msc.npz")]
    assert figure_stem(paths) == "liu_zhu_vs_msc"
    assert run_labels(paths) == ["liu_zhu", "msc"]
    assert run_labels([Path("a/run.npz"), Path("b/run.npz")]) == ["a/run", "b/run"]
    assert figure_stem([Path("a/run.npz"), Path("b/run.npz")]) == "run_x2"


def test_svg_and_pdf_formats(tmp_path, arm2, paper_gains):
    figs = run_figures([_paper_run(arm2, paper_gains)])
    svg = save_run_figures({"error": figs["error"]}, tmp_path, "r", "svg")
    pdf = save_run_figures({"torque": figs["torque"]}, tmp_path, "r", "pdf")
    assert svg == [tmp_path / "r_error.svg"] and pdf == [tmp_path / "r_torque.pdf"]
    assert "<svg" in svg[0].read_text()
    assert pdf[0].read_bytes()[:5] == b"%PDF-"


def test_runs_of_different_arms_and_bad_files_are_refused(tmp_path, arm2, paper_gains, capsys):
    two = _paper_run(arm2, paper_gains).save(tmp_path / "two.npz")
    ur5 = bt.default_experiment(bt.load_robot("ur5"), duration=0.01).run()
    six = ur5.save(tmp_path / "six.npz")
    assert main(["plot", str(two), str(six)]) == 2
    err = capsys.readouterr().err
    assert "six: its joints (shoulder_pan_joint" in err and "of the same arm" in err
    assert not list(tmp_path.glob("*.png"))

    not_run = tmp_path / "notes.npz"
    not_run.write_text("hello")
    assert main(["plot", str(not_run)]) == 2
    assert "notes.npz" in capsys.readouterr().err

    with pytest.raises(bt.InputError, match="'jpg' is not one of png, svg, pdf"):
        save_run_figures(run_figures([ur5]), tmp_path, "x", "jpg")
    with pytest.raises(bt.InputError, match="no run to plot"):
        run_figures([])


def test_a_run_without_effort_limits_says_so():
    t = np.linspace(0.0, 1.0, 11)
    e = np.exp(-t)[:, None]
    z = np.zeros_like(e)
    run = bt.Run(t=t, q=z, v=z, q_des=e, qd_des=z, e=e, xi=z, tau=z, metadata={})
    figs = run_figures([run])
    title = figs["torque"].axes[0].get_title(loc="left")
    assert title == "joint1: no effort limit recorded in the run; no certified bound recorded"
    assert _levels(figs["torque"].axes[0], ":") == set()
