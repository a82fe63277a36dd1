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
from boundtrack.plots.names import FIGURES
from boundtrack.plots.run import run_figures, save_run_figures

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


def test_a_bound_above_the_limit_is_called_uncertified_and_kept_off_a_flattened_scale(arm2):
    """Two runs on one figure: one whose gains Eq. (16) certifies (the paper's: a bound below
    tau_1M = 120 N.m on joint 1, drawn) and one with K_p = 4.5e6 N.m (bound >= K_p pi / 2,
    above tau_1M). The title calls that bound uncertified and off scale and it is not drawn,
    so the panel keeps the torques' scale (a y range within 1.5 tau_1M, where the torques and
    +-tau_1M are)."""
    traj = bt.paper_trajectory()
    runs = []
    for kp in (4.5, 4.5e6):
        gains = bt.Gains.for_robot(arm2, kp=[kp, 4.0], kd=[1.5, 0.5], ke=[3.0, 2.0],
                                   kxi=[3.0, 2.0], u=500.0)
        ctrl = bt.make_controller("liu_zhu", arm2, gains)
        run = bt.simulate(ctrl, traj, 0.3, q0=traj.evaluate(0.0)[0])
        cert = bt.certify(ctrl, traj, 0.3)
        run.metadata["certified_bound"] = [j.bound for j in cert.joints]
        runs.append((run, cert.joints[0].bound))
    (good, within), (bad, above) = runs
    assert within < 120.0 < 4.5e6 * np.pi / 2 <= above
    ax = run_figures([good, bad], labels=["paper", "stiff"])["torque"].axes[0]
    title = ax.get_title(loc="left").replace("\n", " ")  # the title wraps
    assert rf"certified $|\tau_{{1}}| \leq$ {within:.4g} N.m" in title
    assert rf"bound {above:.4g} N.m (off scale) above $\tau_{{1M}}$: gains not certified" in title
    assert _levels(ax, "-.") == {within, -within}
    assert _levels(ax, ":") == {120.0, -120.0}
    assert max(abs(y) for y in ax.get_ylim()) < 1.5 * 120.0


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
    assert "one boundtrack plot per arm" in err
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


# ----------------------------------------------------------------------------------------------
# the paper's figures


@pytest.fixture(scope="module")
def short_study():
    from boundtrack.paper.study import run_study

    return run_study(duration=1.0)


def _data_lines(ax) -> list:  # noqa: ANN001
    return [ln for ln in ax.lines if len(ln.get_xdata()) > 2]


def test_paper_figures_use_mathtext_and_legends_outside_the_panels(short_study):
    from boundtrack.paper import figures as F

    limit = np.array(short_study.runs["liu_zhu"].metadata["effort_limit"])
    figs = {"fig1": F.fig1(), "fig2": F.fig2(short_study.fig2_runs),
            "fig3": F.fig3(short_study.runs["liu_zhu"]), "fig4": F.fig4(short_study.runs),
            "fig5": F.fig5(short_study.runs, limit)}
    for name in ("fig2", "fig3", "fig4", "fig5"):
        fig = figs[name]
        assert len(fig.legends) == 1, name  # one legend, outside the panels
        assert all(ax.get_legend() is None for ax in fig.axes), name
    assert figs["fig1"].axes[0].get_ylabel() == r"$\mathrm{Sat}(x, \sigma)$"
    legend = [t.get_text() for t in figs["fig2"].legends[0].get_texts()]
    assert legend[0] == r"$K_e = K_{\xi} = \mathrm{diag}\{2, 1\}$"
    assert "$e_1$ [deg]" in figs["fig4"].axes[0].get_ylabel()


def test_paper_error_figures_zoom_into_the_tail(short_study):
    from boundtrack.paper import figures as F

    fig = F.fig4(short_study.runs)
    panels = [ax for ax in fig.axes if ax.child_axes]
    assert len(panels) == 2
    for ax in panels:
        (inset,) = ax.child_axes
        t0, t1 = inset.get_xlim()
        assert t1 == pytest.approx(1.0)
        # every curve is within the inset's scale over its window, and the band is +-0.02 deg
        for ln in _data_lines(inset):
            assert np.max(np.abs(ln.get_ydata())) <= inset.get_ylim()[1]
            assert ln.get_xdata()[0] >= t0
        (band,) = inset.patches
        assert band.get_extents().height > 0
        assert len(_data_lines(inset)) == 3  # the three controllers


def test_fig3_draws_q_d_over_q_and_the_error_beneath(short_study):
    from boundtrack.paper import figures as F

    run = short_study.runs["liu_zhu"]
    fig = F.fig3(run)
    top, low = fig.axes[0], fig.axes[1]
    q, qd = _data_lines(top)
    assert (q.get_label(), qd.get_label()) == ("actual $q$", "desired $q_d$")  # q_d drawn last
    np.testing.assert_allclose(qd.get_ydata(), np.rad2deg(run.q_des[:, 0]))
    np.testing.assert_allclose(_data_lines(low)[0].get_ydata(), np.rad2deg(run.e[:, 0]))
    assert low.get_ylabel() == "$e_1$ [deg]"


def test_fig5_draws_the_bounded_laws_over_loria_ortega_and_labels_the_limits(short_study):
    from boundtrack.paper import figures as F
    from boundtrack.paper.study import LABELS

    fig = F.fig5(short_study.runs, np.array([120.0, 20.0]))
    full = fig.axes[0]
    order = [ln.get_label() for ln in _data_lines(full)]
    assert order == [LABELS["loria_ortega"], LABELS["msc"], LABELS["liu_zhu"]]
    texts = {t.get_text(): t.get_position()[1] for t in full.texts}
    assert texts == {r"$+\tau_{1M} = 120$ N.m": 120.0, r"$-\tau_{1M} = -120$ N.m": -120.0}
    low, high = full.get_ylim()
    assert high >= 1.2 * 120 and low <= -1.2 * 120  # room for the labels inside the panel
    assert [t.get_text() for t in fig.legends[0].get_texts()][-1] == r"$\pm\tau_{iM}$ (limits)"


# ----------------------------------------------------------------------------------------------
# the sweep report's plots


@pytest.mark.parametrize("name, label", [
    ("kp.joint1", "$K_{p,1}$ [N.m]"),
    ("kxi.joint2", r"$K_{\xi,2}$ [s/rad]"),
    ("u", "$U$ [1/s]"),
    ("encoder_counts", "encoder [counts/rev]"),
    ("mass_error.link2", "mass error, link2 (relative)"),
    ("kp_scale", "factor on $K_{p}$"),
    ("noise", r"noise $\sigma$ [rad]"),
    ("ke.elbow", "$K_{e}$ (elbow) [1/rad]"),
])
def test_sweep_axes_are_named_by_symbol_and_unit(name, label):
    from boundtrack.sweep.report import parameter_label

    assert parameter_label(name, ["joint1", "joint2"]) == label


SWEEP_2X2 = """
[sweep]
name = "two_by_two"
samples = 2
[setup]
robot = { name = "direct_drive_2dof" }
duration = 1.0
[base]
kp = [4.5, 4.0]
kd = [1.5, 0.5]
[grid]
controller = ["liu_zhu", "msc"]
encoder_counts = [4096, 65536]
[grid.kp]
joint1 = [4.5, 12.0]
[random]
mass_error = { uniform = [-0.1, 0.1] }
[report]
heatmap = ["kp.joint1", "encoder_counts"]
"""


def _sweep_result(joints: list[str], text: str = SWEEP_2X2, encoders=(4096, 65536),  # noqa: ANN001, ANN202
                  kps=(4.5, 12.0)):
    """A SweepResult over a grid of controllers x encoders x kp.joint1, two samples per point,
    with a table of known values: member k has RMS ||e|| = 0.001 (k + 1) rad and peak |tau_j|
    = 10 (j + 1) + k N.m; kp.joint1 >= 10 is not certified."""
    import tomllib

    import pandas as pd

    from boundtrack.sweep import parse_sweep
    from boundtrack.sweep.runner import SweepResult

    spec = parse_sweep(tomllib.loads(text), path="t.toml")
    rows, k = [], 0
    for g, (ctrl, enc, kp1) in enumerate([(c, e, p) for c in ("liu_zhu", "msc")
                                          for e in encoders for p in kps]):
        for s in range(2):
            row = {"member": k, "grid_index": g, "sample": s, "controller": ctrl,
                   "encoder_counts": enc, "kp.joint1": kp1, "ok": True, "certified": kp1 < 10,
                   "rms_norm": 0.001 * (k + 1)}
            row |= {f"rms.{j}": 0.0 for j in joints}
            row |= {f"peak_tau.{j}": 10.0 * (i + 1) + k for i, j in enumerate(joints)}
            rows.append(row)
            k += 1
    return SweepResult(spec=spec, out=Path("."), table=pd.DataFrame(rows),
                       effort_limit=[150.0, 150.0, 150.0, 28.0, 28.0, 28.0][: len(joints)])


def _capture(monkeypatch) -> list:  # noqa: ANN001
    from boundtrack.sweep import report

    figs: list = []
    monkeypatch.setattr(report, "save_figure", lambda fig, path, dpi: figs.append(fig) or path)
    return figs


def test_a_two_by_two_heatmap_becomes_bars_of_the_means(monkeypatch):
    from boundtrack.sweep.report import DEG, plot_heatmap

    figs = _capture(monkeypatch)
    assert plot_heatmap(_sweep_result(["joint1", "joint2"]), Path("h.png")) == Path("h.png")
    (fig,) = figs
    liu = fig.axes[0]
    assert liu.get_title() == "liu_zhu" and liu.get_xlabel() == "$K_{p,1}$ [N.m]"
    assert not liu.images  # bars, not a heatmap
    bars = liu.patches
    # liu_zhu: grid points (4096, 4.5), (4096, 12), (65536, 4.5), (65536, 12) hold members
    # 0-1, 2-3, 4-5, 6-7: means 1.5, 3.5, 5.5, 7.5 mrad; bars grouped by K_p,1, one per encoder
    heights = [b.get_height() for b in bars]
    np.testing.assert_allclose(heights, np.array([1.5, 3.5, 5.5, 7.5]) * 1e-3 * DEG)
    assert [bool(b.get_hatch()) for b in bars] == [False, True, False, True]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["encoder = 4096 counts/rev", "encoder = 65536 counts/rev"]
    assert fig.axes[1].get_ylabel() == ""  # shared y: labelled once


def test_a_heatmap_numbers_its_cells_in_ink_that_reads(monkeypatch):
    from boundtrack.sweep.report import plot_heatmap

    kps, encoders = (4.5, 12.0, 20.0), (1024, 4096, 65536)
    text = SWEEP_2X2.replace("joint1 = [4.5, 12.0]", "joint1 = [4.5, 12.0, 20.0]").replace(
        "encoder_counts = [4096, 65536]", "encoder_counts = [1024, 4096, 65536]")
    result = _sweep_result(["joint1", "joint2"], text, encoders, kps)
    figs = _capture(monkeypatch)
    plot_heatmap(result, Path("h.png"))
    liu, msc = figs[0].axes[:2]
    assert liu.images and liu.get_ylabel() == "encoder [counts/rev]" and msc.get_ylabel() == ""
    # liu_zhu's nine points hold members (0, 1), (2, 3), ...: means 1.5, 3.5, ... 17.5 mrad [deg]
    cells = {t.get_text(): t.get_color() for t in liu.texts}
    assert list(cells) == ["0.0859", "0.201", "0.315", "0.430", "0.544", "0.659", "0.773",
                           "0.888", "1.00"]
    # viridis_r over both panels: the smallest mean is bright yellow (black ink), the largest
    # (msc's last, 35.5 mrad = 2.03 deg) dark purple (white ink)
    assert cells["0.0859"] == "k"
    assert {t.get_text(): t.get_color() for t in msc.texts}["2.03"] == "w"


def test_a_heatmap_cell_whose_members_all_failed_says_so(monkeypatch):
    """A cell with no member that ran to the end has no mean: it reads 'all failed', not a
    blank cell a reader takes for a missing value."""
    from boundtrack.sweep.report import FAILED, plot_heatmap

    kps, encoders = (4.5, 12.0, 20.0), (1024, 4096, 65536)
    text = SWEEP_2X2.replace("joint1 = [4.5, 12.0]", "joint1 = [4.5, 12.0, 20.0]").replace(
        "encoder_counts = [4096, 65536]", "encoder_counts = [1024, 4096, 65536]")
    result = _sweep_result(["joint1", "joint2"], text, encoders, kps)
    t = result.table
    t.loc[t["grid_index"] == 0, ["ok", "rms_norm"]] = [False, np.nan]  # liu_zhu (1024, 4.5)
    figs = _capture(monkeypatch)
    plot_heatmap(result, Path("h.png"))
    liu = figs[0].axes[0]
    (failed,) = [tx for tx in liu.texts if tx.get_text() == FAILED]
    assert failed.get_position() == (0, 0)  # column K_p,1 = 4.5, row 1024 counts/rev
    assert len(liu.texts) == 9


def test_a_heatmap_cell_some_of_whose_members_failed_counts_them(monkeypatch):
    """A cell's mean is over the members that ran to the end, and it says how many did not:
    member 1 of liu_zhu's (1024, 4.5) cell failed with a partial run's RMS of 1 rad, which no
    mean takes; member 0 alone gives 1 mrad = 0.0573 deg."""
    from boundtrack.sweep.report import plot_heatmap

    kps, encoders = (4.5, 12.0, 20.0), (1024, 4096, 65536)
    text = SWEEP_2X2.replace("joint1 = [4.5, 12.0]", "joint1 = [4.5, 12.0, 20.0]").replace(
        "encoder_counts = [4096, 65536]", "encoder_counts = [1024, 4096, 65536]")
    result = _sweep_result(["joint1", "joint2"], text, encoders, kps)
    t = result.table
    t.loc[t["member"] == 1, ["ok", "rms_norm"]] = [False, 1.0]
    figs = _capture(monkeypatch)
    plot_heatmap(result, Path("h.png"))
    liu = figs[0].axes[0]
    cells = {tx.get_position(): tx.get_text() for tx in liu.texts}
    assert cells[(0, 0)] == "0.0573\n1/2 failed" and cells[(1, 0)] == "0.201"
    assert "k/N failed: the mean of the members that ran to the end" in (
        figs[0]._suptitle.get_text().replace("\n", " "))
    # summary.md's tables leave the setting out, and say so: 9 K_p x encoder points x 2 laws
    from boundtrack.sweep.report import _md_best

    t["peak_ratio"], t["limit_hit"] = 0.5, False  # columns the table's tests did not need
    assert ("1 of 18 setting(s) had a member that failed (see Failures above) and are left out "
            "of these tables.") in _md_best(result)


def test_many_joint_distributions_are_a_grid_with_a_colour_legend(monkeypatch):
    from types import SimpleNamespace

    from boundtrack.sweep.report import plot_distributions

    joints = [f"joint{i}" for i in range(1, 7)]
    figs = _capture(monkeypatch)
    plot_distributions(_sweep_result(joints), SimpleNamespace(joints=joints), Path("."))
    rms, torque = figs
    for fig in (rms, torque):
        legend = [t.get_text() for t in fig.legends[0].get_texts()]
        assert legend[:2] == ["liu_zhu", "msc"]
    assert rms.axes[0].get_xlabel() == "setting (grid point)"
    axes = torque.axes
    assert len({round(ax.get_position().x0, 3) for ax in axes}) == 3  # three columns
    assert len({round(ax.get_position().y0, 3) for ax in axes}) == 2
    for i, ax in enumerate(axes):
        (label,) = ax.texts
        lim = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)[i]
        assert label.get_text() == rf"$\tau_{{{i + 1}M}} = {lim:g}$ N.m"
        assert ax.get_ylim()[1] >= 1.15 * lim  # the label above its line is inside the panel


def _tick_labels_apart(fig) -> None:  # noqa: ANN001
    """Drawn, the visible x tick labels of every panel neither overlap nor leave the figure."""
    renderer = fig.canvas.get_renderer()
    fig.draw(renderer)
    for ax in fig.axes:
        boxes = [t.get_window_extent(renderer) for t in ax.get_xticklabels()
                 if t.get_visible() and t.get_text()]
        if not ax.xaxis.get_tick_params().get("labelbottom", True):
            continue
        for a, b in zip(boxes, boxes[1:]):
            assert a.x1 <= b.x0, (a, b)
        for b in boxes:
            assert fig.bbox.x0 <= b.x0 and b.x1 <= fig.bbox.x1 and b.y0 >= fig.bbox.y0, b


@pytest.mark.parametrize("joints", [["joint1", "joint2"], ["joint1", "joint2", "joint3"]])
def test_the_distributions_name_each_setting_by_its_parameters_and_units(monkeypatch, joints):
    """Each box is labelled with its controller and its grid values named with their units,
    never bare numbers ('4096 · 4.5'); drawn, the labels stay apart and inside the figure."""
    from types import SimpleNamespace

    from boundtrack.sweep.report import plot_distributions

    figs = _capture(monkeypatch)
    plot_distributions(_sweep_result(joints), SimpleNamespace(joints=joints), Path("."))
    for fig in figs:
        ax = next(ax for ax in fig.axes if ax.get_xlabel())
        ticks = [t.get_text() for t in ax.get_xticklabels()]
        assert ticks[0] == "liu_zhu\nencoder = 4096 counts/rev\n$K_{p,1}$ = 4.5 N.m"
        assert ticks[-1] == "msc\nencoder = 65536 counts/rev\n$K_{p,1}$ = 12 N.m"
        assert ax.get_xlabel() == "setting (grid point)"
        _tick_labels_apart(fig)


def test_grid_values_every_setting_shares_are_said_once_in_the_title(monkeypatch):
    """A grid axis of one value is not repeated under every box: the title says it."""
    from types import SimpleNamespace

    from boundtrack.sweep.report import plot_distributions

    figs = _capture(monkeypatch)
    result = _sweep_result(["joint1", "joint2"], SWEEP_2X2.replace(
        "encoder_counts = [4096, 65536]", "encoder_counts = [4096]"), encoders=(4096,))
    plot_distributions(result, SimpleNamespace(joints=["joint1", "joint2"]), Path("."))
    rms, torque = figs
    ticks = [t.get_text() for t in rms.axes[0].get_xticklabels()]
    assert ticks == ["liu_zhu\n$K_{p,1}$ = 4.5 N.m", "liu_zhu\n$K_{p,1}$ = 12 N.m",
                     "msc\n$K_{p,1}$ = 4.5 N.m", "msc\n$K_{p,1}$ = 12 N.m"]
    assert rms.axes[0].get_title().endswith("\nevery setting at encoder = 4096 counts/rev")
    assert torque.get_suptitle().endswith("\nevery setting at encoder = 4096 counts/rev")


def test_the_sweep_figures_wrap_a_long_sweep_name_inside_the_figure(monkeypatch):
    """A sweep named at length: every title is wrapped to the figure's width, none cut off."""
    from types import SimpleNamespace

    from boundtrack.sweep.report import plot_distributions, plot_heatmap

    name = "robustness_of_the_bounded_controllers_to_payload_and_encoder_resolution_study"
    text = SWEEP_2X2.replace('name = "two_by_two"', f'name = "{name}"')
    result = _sweep_result(["joint1", "joint2"], text)
    figs = _capture(monkeypatch)
    plot_heatmap(result, Path("h.png"))
    plot_distributions(result, SimpleNamespace(joints=["joint1", "joint2"]), Path("."))
    assert len(figs) == 3
    for fig in figs:
        renderer = fig.canvas.get_renderer()
        fig.draw(renderer)
        titles = [t for t in [fig._suptitle, *(ax.title for ax in fig.axes)] if t and t.get_text()]
        assert any(name in t.get_text().replace("\n", " ") for t in titles)
        for t in titles:
            box = t.get_window_extent(renderer)
            assert fig.bbox.x0 - 0.5 <= box.x0 and box.x1 <= fig.bbox.x1 + 0.5, t.get_text()


def test_many_settings_of_long_names_turn_their_labels_upright_apart(monkeypatch):
    """Twelve settings whose labels are wider than a box would make a figure 20 in wide: the
    labels stand upright instead, still apart and inside the figure."""
    from types import SimpleNamespace

    from boundtrack.sweep.report import MAX_WIDTH, plot_distributions

    text = SWEEP_2X2.replace("joint1 = [4.5, 12.0]", "joint1 = [4.5, 12.0, 20.0]").replace(
        "encoder_counts = [4096, 65536]", "encoder_counts = [1024, 4096, 65536]")
    result = _sweep_result(["joint1", "joint2"], text, (1024, 4096, 65536), (4.5, 12.0, 20.0))
    figs = _capture(monkeypatch)
    plot_distributions(result, SimpleNamespace(joints=["joint1", "joint2"]), Path("."))
    for fig in figs:
        assert fig.get_figwidth() <= MAX_WIDTH
        ax = next(ax for ax in fig.axes if ax.get_xlabel())
        assert {t.get_rotation() for t in ax.get_xticklabels()} == {90.0}
        _tick_labels_apart(fig)


@pytest.mark.parametrize("name, label", [
    ("kp.quill", "$K_{p,3}$ [N]"),
    ("kd.j1", "$K_{d,1}$ [N.m]"),
    ("ke.quill", "$K_{e,3}$ [1/m]"),
    ("kxi.quill", r"$K_{\xi,3}$ [s/m]"),
    ("q0.quill", "$q_{0,3}$ [m]"),
    ("e0.j2", "$e_{0,2}$ [rad]"),
    ("u.quill", "$U_{3}$ [1/s]"),
    ("noise", r"noise $\sigma$ [rad; m on quill]"),
    ("kp", "$K_{p}$ [N.m; N on quill]"),
])
def test_a_prismatic_joints_axes_are_in_newtons_and_metres(name, label):
    from boundtrack.sweep.report import parameter_label

    assert parameter_label(name, ["j1", "j2", "quill"], {"quill"}) == label
    assert parameter_label("ke", ["slide"], {"slide"}) == "$K_{e}$ [1/m]"  # prismatic only


def _table_of(spec, joints: list[str], effort_limit: list[float]):  # noqa: ANN001, ANN202
    """A SweepResult of ``spec``'s grid (liu_zhu, two samples per point), member k with RMS
    ||e|| = 0.001 (k + 1) rad and peak |tau_j| = 10 (j + 1) + k; every member certified."""
    import itertools

    import pandas as pd

    from boundtrack.sweep.runner import SweepResult

    grid = [a for a in spec.grid if a.name != "controller"]
    rows, k = [], 0
    for g, values in enumerate(itertools.product(*(a.values for a in grid))):
        for s in range(2):
            row = {"member": k, "grid_index": g, "sample": s, "controller": "liu_zhu",
                   "ok": True, "certified": True, "rms_norm": 0.001 * (k + 1)}
            row |= {a.name: v for a, v in zip(grid, values)}
            row |= {f"rms.{j}": 0.0 for j in joints}
            row |= {f"peak_tau.{j}": 10.0 * (i + 1) + k for i, j in enumerate(joints)}
            rows.append(row)
            k += 1
    return SweepResult(spec=spec, out=Path("."), table=pd.DataFrame(rows),
                       effort_limit=effort_limit)


SWEEP_SCARA = f"""
[sweep]
name = "scara_gains"
samples = 2
[setup]
robot = {{ path = "{DATA / 'scara.urdf'}" }}
duration = 0.5
[setup.trajectory]
type = "ramped_sinusoid"
offset = [0.0, 0.0, 0.1]
amplitude = [0.2, 0.2, 0.02]
omega = 1.0
[base]
kp = [4.0, 2.0, 10.0]
kd = [1.0, 0.5, 2.0]
[grid.kp]
j2 = [1.0, 2.0, 3.0]
quill = [5.0, 10.0, 20.0]
[random]
mass_error = {{ uniform = [-0.1, 0.1] }}
"""


def test_sweep_figures_of_a_prismatic_joint_are_in_newtons(monkeypatch):
    """scara.urdf's quill is prismatic: its K_p and its peak force in N, tau_M = 100 N."""
    import tomllib
    from types import SimpleNamespace

    from boundtrack.sweep import parse_sweep
    from boundtrack.sweep.report import plot_distributions, plot_heatmap

    joints = ["j1", "j2", "quill"]
    spec = parse_sweep(tomllib.loads(SWEEP_SCARA), path="t.toml")
    result = _table_of(spec, joints, [40.0, 20.0, 100.0])
    figs = _capture(monkeypatch)
    plot_heatmap(result, Path("h.png"))
    plot_distributions(result, SimpleNamespace(joints=joints), Path("."))
    heat, rms, torque = figs
    assert heat.axes[0].get_xlabel() == "$K_{p,2}$ [N.m]"
    assert heat.axes[0].get_ylabel() == "$K_{p,3}$ [N]"
    assert "$K_{p,3}$ [N]" in heat.texts[0].get_text()  # the title names both axes
    assert not [p for p in heat.axes[0].patches if str(p.get_gid()).startswith("paper")]
    ticks = [t.get_text() for t in rms.axes[0].get_xticklabels()]
    assert ticks[:2] == ["$K_{p,2}$ = 1 N.m\n$K_{p,3}$ = 5 N",
                         "$K_{p,2}$ = 1 N.m\n$K_{p,3}$ = 10 N"]
    assert rms.axes[0].get_xlabel() == "setting (grid point) of liu_zhu"
    j1, _, quill = torque.axes
    assert j1.get_ylabel() == r"peak $|\tau_{1}|$ [N.m]"
    assert quill.get_ylabel() == r"peak $|\tau_{3}|$ [N]"
    assert [t.get_text() for t in quill.texts] == [r"$\tau_{3M} = 100$ N"]
    assert "peak torque (force) per joint" in torque.texts[0].get_text()
    # ||e|| sums rad and m on this arm: SI, not degrees
    assert rms.axes[0].get_ylabel() == r"RMS $\|e\|$ [rad, m]"
    assert heat.axes[-1].get_ylabel() == r"mean RMS $\|e\|$ [rad, m]"  # the colour bar


def test_the_paper_sweeps_heatmap_marks_the_papers_own_error_gains(monkeypatch):
    """examples/sweep_error_gains.toml: K_e = K_xi = diag{3, 2} (Table 2) outlined, Fig. 2's
    diag{2, 1} and diag{5, 1.5} dashed, with a legend; not on a sweep of another plane."""
    from boundtrack.sweep import load_sweep
    from boundtrack.sweep.report import PAPER_MARKS, paper_points, plot_heatmap

    spec = load_sweep(Path(__file__).parent.parent / "examples" / "sweep_error_gains.toml")
    result = _table_of(spec, ["joint1", "joint2"], [120.0, 20.0])
    assert sorted(paper_points(result, "ke.joint1", "ke.joint2")) == [
        (2.0, 1.0, "fig2"), (3.0, 2.0, "table2"), (5.0, 1.5, "fig2")]
    figs = _capture(monkeypatch)
    plot_heatmap(result, Path("h.png"))
    (fig,) = figs
    marks = {(p.get_gid(), p.get_x() + p.get_width() / 2, p.get_y() + p.get_height() / 2)
             for p in fig.axes[0].patches if str(p.get_gid()).startswith("paper")}
    # cells (column, row): K_e,1 in 1..6, K_e,2 in 1, 1.5, ..., 3
    assert {(g, round(x, 6), round(y, 6)) for g, x, y in marks} == {
        ("paper:table2", 2.0, 2.0), ("paper:fig2", 1.0, 0.0), ("paper:fig2", 4.0, 1.0)}
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == [PAPER_MARKS["table2"][0], PAPER_MARKS["fig2"][0]]
    # the paper's K_p = diag{4.5, 4} in the K_p plane of the same arm: one point, Table 2's
    assert paper_points(result, "kp.joint1", "kp.joint2") == [(4.5, 4.0, "table2")]
    assert paper_points(result, "ke.joint1", "encoder_counts") == []




def test_a_sweep_on_prismatic_joints_only_gives_its_rms_in_metres(monkeypatch, tmp_path):
    """No joint turns: RMS ||e|| is in m (not 'rad, m') in the heatmap and summary.md."""
    import tomllib

    from boundtrack.sweep import parse_sweep
    from boundtrack.sweep.report import plot_heatmap, rms_unit

    urdf = DATA / "slider.urdf"  # one prismatic joint
    spec = parse_sweep(tomllib.loads(f"""
[sweep]
name = "slider"
[setup]
robot = {{ path = "{urdf}" }}
duration = 0.5
[setup.trajectory]
type = "ramped_sinusoid"
offset = [0.0]
amplitude = [0.05]
omega = 1.0
[base]
kp = 18.0
kd = 7.0
[grid.kp]
rail = [10.0, 20.0]
[grid.kd]
rail = [4.0, 8.0]
"""), path="t.toml")
    result = _table_of(spec, ["rail"], [80.0])
    figs = _capture(monkeypatch)
    plot_heatmap(result, Path("h.png"))
    (heat,) = figs
    assert heat.axes[0].get_ylabel() == r"mean RMS $\|e\|$ [m]"
    assert rms_unit(result) == (1.0, "m")  # summary.md's tables and its Units line


def _flat_run(e: float) -> bt.Run:
    """1 s of a one-joint prismatic run whose error stays at ``e`` [m]."""
    t = np.linspace(0.0, 1.0, 101)
    err = np.full((t.size, 1), e)
    z = np.zeros_like(err)
    return bt.Run(t=t, q=z, v=z, q_des=err, qd_des=z, e=err, xi=z, tau=z,
                  metadata={"joint_units": ["m"], "joint_names": ["rail"], "robot": "slider"})


def test_the_error_legend_names_a_settling_line_only_when_one_is_drawn():
    never = run_figures([_flat_run(2e-4)])["error"]  # outside the 0.1 mm band throughout
    assert not never.axes[0].lines[1:]  # the error curve, no settling line
    assert "settled (stays in the band)" not in [t.get_text() for t in never.legends[0].texts]
    settled = run_figures([_flat_run(5e-5)])["error"]  # inside it from t = 0
    assert [ln.get_xdata()[0] for ln in settled.axes[0].lines[1:]] == [0.0]
    assert "settled (stays in the band)" in [t.get_text() for t in settled.legends[0].texts]


def test_the_effort_figure_of_a_prismatic_arm_speaks_of_force():
    fig = run_figures([_flat_run(1e-3)])["torque"]
    assert fig.get_suptitle() == r"slider: applied force $\tau$ against its limits"
    assert fig.axes[0].get_ylabel() == r"$\tau_{1}$ [N]"
    mixed = _flat_run(1e-3)
    mixed.metadata["joint_units"] = ["rad"]  # a revolute arm: torque
    assert "applied torque $\\tau$" in run_figures([mixed])["torque"].get_suptitle()


# ----------------------------------------------------------------------------------------------
# runs that stopped early, runs of one sample, non-finite samples, long titles


def _inside_figure(fig) -> bool:  # noqa: ANN001
    """Whether the suptitle and every panel title lie inside the figure once drawn."""
    renderer = fig.canvas.get_renderer()
    fig.draw(renderer)
    box = fig.bbox
    texts = [fig._suptitle] + [ax._left_title for ax in fig.axes]
    return all(box.x0 - 0.5 <= t.get_window_extent(renderer).x0
               and t.get_window_extent(renderer).x1 <= box.x1 + 0.5 for t in texts if t)


def test_a_run_that_stopped_early_says_where_and_why(arm2, paper_gains):
    run = _paper_run(arm2, paper_gains)
    run.success, run.message = False, "the run diverged at t = 0.2 s: a joint speed reached 2e3"
    run.metadata["duration"] = 10.0
    for fig in run_figures([run], ["partial"]).values():
        title = fig.get_suptitle()
        assert "partial stopped early (last sample at t\u00a0=\u00a00.2\u00a0s of 10 s)" in title
        assert "a joint speed reached 2e3" in title.replace("\n", " ")
        assert _inside_figure(fig)


def test_a_run_of_one_sample_is_drawn_as_points_on_a_time_axis_from_it(arm2, paper_gains):
    full = _paper_run(arm2, paper_gains)
    one = bt.Run(t=full.t[:1], q=full.q[:1], v=full.v[:1], q_des=full.q_des[:1],
                 qd_des=full.qd_des[:1], e=full.e[:1], xi=full.xi[:1], tau=full.tau[:1],
                 metadata=dict(full.metadata, duration=10.0), success=False,
                 message="the run diverged at t = 0.01 s")
    figs = run_figures([one], ["one"])
    for fig in figs.values():
        assert fig.axes[0].get_xlim() == (0.0, 10.0)  # from the sample to the planned end
        data = [ln for ax in fig.axes for ln in ax.lines if len(ln.get_xdata()) == 1
                and ln.get_linestyle() != ":"]
        assert data and all(ln.get_marker() == "o" for ln in data)
    # e(0) = (5, 10) deg: the point is on the error panels
    assert figs["error"].axes[1].lines[0].get_ydata()[0] == pytest.approx(np.deg2rad(10.0))


def test_nan_and_inf_samples_are_left_out_and_named(arm2, paper_gains, recwarn):
    run = _paper_run(arm2, paper_gains)
    run.e[50:60, 0] = np.nan
    run.xi[100:, 1] = np.inf
    run.tau[7, 1] = -np.inf
    figs = run_figures([run], ["bad"])  # no 'Axis limits cannot be NaN or Inf'
    note = figs["filter"].get_suptitle().replace("\n", " ")
    n = 10 + (run.t.size - 100) + 1  # rows with a non-finite value
    assert rf"bad: $e$, $\xi$, $\tau$ not finite (NaN or inf) at {n} of {run.t.size}" in note
    lo, hi = figs["filter"].axes[1].get_ylim()
    assert np.isfinite([lo, hi]).all() and hi > 0
    nothing = bt.Run(t=run.t, q=run.q, v=run.v, q_des=run.q_des, qd_des=run.qd_des,
                     e=np.full_like(run.e, np.nan), xi=np.full_like(run.e, np.nan),
                     tau=np.full_like(run.e, np.nan), metadata=run.metadata)
    run_figures([nothing])
    assert not [w for w in recwarn.list if issubclass(w.category, RuntimeWarning)]


def test_long_titles_are_wrapped_inside_the_figure(arm2, paper_gains):
    run = _paper_run(arm2, paper_gains)
    run.metadata["joint_names"] = ["a_rather_long_shoulder_joint_name_" * 2 + "1", "elbow"]
    run.metadata["effort_limit"] = [120.0, 20.0]
    run.metadata["certified_bound"] = [119.98765, 19.87654]
    for fig in run_figures([run, run], ["first run", "second run"]).values():
        assert _inside_figure(fig)
    # 'direct_drive_2dof: tracking error ... linear inside the band)' is wider than 6.4 in
    error = run_figures([run])["error"]
    assert "\n" in error.get_suptitle() and _inside_figure(error)



def test_the_torque_legend_says_when_the_torque_was_clipped(arm2, paper_gains):
    run = _paper_run(arm2, paper_gains)
    run.metadata["clip"] = True
    legend = [t.get_text() for t in run_figures([run])["torque"].legends[0].texts]
    assert r"$\pm\tau_M$ (effort limit; torque clipped at it)" in legend


DIVERGING = """\
duration = 10.0
controller = "loria_ortega"
mode = "sampled"
[robot]
name = "direct_drive_2dof"
[trajectory]
type = "paper"
[gains]
kp = [1000.0, 1000.0]
kd = [150.0, 10.0]
u = 500.0
[initial]
q0 = [0.0, 0.0]
[sampled]
rate = 100.0
"""


def test_track_plot_of_a_run_that_diverges_draws_the_partial_run(tmp_path, capsys):
    # K_p = 1000 N.m at 100 Hz on the 2-DOF arm: the sampled loop is unstable within 0.1 s
    config = tmp_path / "unstable.toml"
    config.write_text(DIVERGING)
    out = tmp_path / "unstable.npz"
    assert main(["track", str(config), "--out", str(out), "--plot", "--no-progress"]) == 3
    assert "diverged" in capsys.readouterr().err
    run = bt.load_run(out)
    assert not run.success and run.t[-1] < 1.0
    _assert_pngs(tmp_path, "unstable")
