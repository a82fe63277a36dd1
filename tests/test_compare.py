"""``compare``: the bounded law beside computed torque, PD+ and saturated PD + G.

On the paper's setting (a short run): the table holds every controller and initial error, the
bounded law's demanded torque stays inside its certified bound and is never clipped, computed
torque demands more than tau_M at the largest offset and is clipped there, the baselines' gains
give the bounded law's linearised bandwidth (closed-form M of the paper), files are written.
"""

from __future__ import annotations

import csv
import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.cli.main import main
from boundtrack.experiment.compare import cases, compare, write_comparison

PAPER = Path(__file__).resolve().parents[1] / "examples" / "paper_2dof.toml"
PANDA = PAPER.with_name("panda.toml")
DURATION = 0.3  # [s]
CONTROLLERS = ("liu_zhu (certified)", "computed torque", "PD+ (loria_ortega)", "saturated PD + G")
CASES = ("experiment", "0.1 rad", "0.5 rad", "1 rad", "2 rad")


@pytest.fixture(scope="module")
def paper_setting() -> bt.Experiment:
    return replace(bt.load_experiment(PAPER), duration=DURATION)


@pytest.fixture(scope="module")
def comparison(paper_setting):  # noqa: ANN001, ANN201
    return compare(paper_setting)


@pytest.fixture(scope="module")
def written(comparison, tmp_path_factory) -> dict[str, Path]:  # noqa: ANN001
    files = write_comparison(comparison, tmp_path_factory.mktemp("compare"))
    return {f.suffix: f for f in files}


def _rows(written: dict[str, Path]) -> dict[tuple[str, str], dict[str, str]]:
    with open(written[".csv"], newline="", encoding="utf-8") as fh:
        return {(r["controller"], r["case"]): r for r in csv.DictReader(fh)}


def test_the_table_has_every_controller_and_offset(written) -> None:
    rows = _rows(written)
    assert set(rows) == set(itertools.product(CONTROLLERS, CASES))
    text = written[".md"].read_text(encoding="utf-8")
    for c, k in itertools.product(CONTROLLERS, CASES):
        assert f"| {k} | {c} |" in text
    png = written[".png"].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_the_bounded_law_stays_inside_its_certified_bound(comparison, paper_setting, arm2,
                                                          written) -> None:
    gains = bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2], u=500)
    ctrl = bt.make_controller("liu_zhu", arm2, gains)
    cert = bt.certify(ctrl, paper_setting.trajectory, DURATION)
    assert cert.certified  # the paper's gains are certified: compare keeps them
    bound = np.array([j.bound for j in cert.joints])
    assert np.all(bound < arm2.effort_limit)
    rows = _rows(written)
    for case in CASES:
        o = comparison.outcome("liu_zhu (certified)", case)
        # never clipped (the compiled tick and torque_many may differ in the last bit) ...
        assert np.all(np.abs(o.run.tau) < arm2.effort_limit)
        np.testing.assert_allclose(o.run.tau, o.demanded, rtol=1e-12, atol=1e-12)
        assert np.all(o.peak_demanded <= bound)  # ... as certified
        assert float(rows[("liu_zhu (certified)", case)]["clipped_share"]) == 0.0


def test_computed_torque_is_clipped_at_the_largest_offset(comparison, paper_setting, arm2,
                                                          written) -> None:
    o = comparison.outcome("computed torque", "2 rad")
    lim = arm2.effort_limit
    # the demanded torque is the law at the recorded states, evaluated here independently
    _, vd, ad = paper_setting.trajectory.evaluate_many(o.run.t)
    ctrl = comparison.contenders[1].controller
    by_hand = np.array([ctrl.torque(q, e, xi, v, a)
                        for q, e, xi, v, a in zip(o.run.q, o.run.e, o.run.xi, vd, ad)])
    np.testing.assert_allclose(o.demanded, by_hand, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(o.run.tau, np.clip(by_hand, -lim, lim))  # applied = clipped
    row = _rows(written)[("computed torque", "2 rad")]
    assert float(row["peak_demanded_over_tau_max"]) > 1.0
    share = float(row["clipped_share"])
    assert share > 0.0
    assert share == pytest.approx(np.mean(np.any(np.abs(by_hand) >= lim, axis=1)))


def test_the_baselines_share_the_bounded_laws_bandwidth(comparison, paper_setting) -> None:
    """Closed-form M of the paper: M_11 = 3.3 + 0.24 cos q_2, M_22 = 0.11 [kg.m^2] at q_d(0)."""
    q2 = paper_setting.trajectory.evaluate(0.0)[0][1]
    m = np.array([3.3 + 0.24 * np.cos(q2), 0.11])
    k, d = np.array([4.5 * 3, 4.0 * 2]), np.array([1.5 * 3, 0.5 * 2])  # k_p K_e, k_d K_xi
    np.testing.assert_allclose(comparison.bandwidth.inertia, m, rtol=1e-9)
    gains = {c.label: c.controller.gains for c in comparison.contenders}
    ct = gains["computed torque"]
    np.testing.assert_allclose(ct.kp, k / m, rtol=1e-9)  # omega^2 [1/s^2]
    np.testing.assert_allclose(ct.kd, d / m, rtol=1e-9)  # 2 zeta omega [1/s]
    pd = gains["PD+ (loria_ortega)"]
    np.testing.assert_allclose([pd.kp, pd.kd], [k, d], rtol=1e-12)
    spd = gains["saturated PD + G"]
    np.testing.assert_allclose([spd.kp, spd.kd, spd.ke, spd.kxi],
                               [[4.5, 4.0], [1.5, 0.5], [3, 2], [3, 2]], rtol=1e-12)


def test_offsets_are_clipped_to_the_joint_limits() -> None:
    ex = bt.load_experiment(PANDA, check=False)
    robot, qd0 = ex.robot, ex.trajectory.evaluate(0.0)[0]
    up, down = robot.upper - qd0, qd0 - robot.lower
    for case in cases(ex, (0.1, 2.0, 10.0))[1:]:
        assert np.all(case.q0 >= robot.lower) and np.all(case.q0 <= robot.upper)
        # the full offset where one side has room for it, else as far as the roomier side goes
        np.testing.assert_allclose(np.abs(case.q0 - qd0), np.minimum(case.offset,
                                                                     np.maximum(up, down)))
    assert np.all(np.maximum(up, down) < 10.0)  # so the 10 rad offset was clipped on every joint
    # the labels say where the limits kept a joint from the full offset: 0.1 rad fits every
    # joint of the Panda (its narrowest range is 3.0 rad), 10 rad none
    labels = [c.label for c in cases(ex, (0.1, 10.0))]
    assert labels[1] == "0.1 rad" and labels[2] == "10 rad (limits reached)"


def test_compare_on_the_command_line(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    status = main(["compare", str(PAPER), "--duration", "0.2", "--offsets", "2",
                   "--out", str(out), "--no-progress"])
    assert status == 0
    assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.md", "compare.png"]
    assert "| 2 rad | computed torque |" in capsys.readouterr().out


def test_bad_offsets_are_refused(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["compare", str(PAPER), "--offsets", "0.1,-1", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "not a list of positive numbers [rad, m on prismatic joints]" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_an_unbounded_reference_is_refused(tmp_path, capsys) -> None:
    cfg = tmp_path / "pd.toml"
    cfg.write_text(PAPER.read_text(encoding="utf-8").replace('controller = "liu_zhu"',
                                                              'controller = "loria_ortega"')
                   .replace("ke = [3.0, 2.0]", "ke = 1.0").replace("kxi = [3.0, 2.0]",
                                                                    "kxi = 1.0"))
    status = main(["compare", str(cfg), "--out", str(tmp_path / "out")])
    assert status == 2
    err = capsys.readouterr().err
    assert "pd.toml" in err and "bounded instance of Eq. (14)" in err and "liu_zhu" in err
    assert not (tmp_path / "out").exists()


def test_an_offset_equal_to_the_experiments_error_is_not_run_twice() -> None:
    ex = bt.load_experiment(PAPER.with_name("ur5.toml"))  # q(0) = q_d(0) - 0.1 rad
    labels = [c.label for c in cases(ex, (0.1, 0.5))]
    assert labels == ["experiment = 0.1 rad", "0.5 rad"]


DATA = Path(__file__).resolve().parent / "data"


def _short_comparison(urdf: Path):  # noqa: ANN202
    ex = bt.default_experiment(bt.load_urdf(urdf), duration=0.05)
    return compare(ex, offsets=(0.01,))


def test_a_mixed_arm_reports_its_prismatic_joint_in_newtons_and_kilograms() -> None:
    """scara.urdf's quill is prismatic: its gains and tau_M in N, its M_ii in kg."""
    md = _short_comparison(DATA / "scara.urdf").markdown()
    assert "tau_M = [40, 20, 100] N.m; N on quill." in md
    assert "kg.m^2; kg on quill." in md
    bounded = next(line for line in md.splitlines() if line.startswith("| liu_zhu"))
    assert bounded.count("N.m; N on quill") == 2  # K_p and K_d
    ct = next(line for line in md.splitlines() if line.startswith("| computed torque"))
    assert "1/s^2" in ct and "N.m" not in ct
    assert "| 0.01 rad or m |" in md


def test_an_arm_of_prismatic_joints_only_is_reported_in_metres_and_newtons() -> None:
    md = _short_comparison(DATA / "slider.urdf").markdown()
    assert "N.m" not in md and "rad or m" not in md and "kg.m^2" not in md
    assert "tau_M = [80] N." in md and "] kg." in md
    assert "| max abs e(0) [m] | RMS of e [m] |" in md
    assert "| 0.01 m | liu_zhu (certified) |" in md


def test_offsets_clipped_to_the_same_initial_state_are_run_once() -> None:
    """slider.urdf's stroke is 0.3 m either side of 0: offsets of 1 m and 2 m both end at its
    limit, one initial state, so one case labelled with both."""
    ex = bt.default_experiment(bt.load_urdf(DATA / "slider.urdf"), duration=0.05)
    found = cases(ex, (0.01, 1.0, 2.0))
    assert [c.label for c in found][1:] == ["0.01 m", "1 m = 2 m (limits reached)"]
    assert len({tuple(c.q0) for c in found}) == len(found)  # no initial state twice
    assert found[2].offset == 1.0
    assert np.isin(found[2].q0, [ex.robot.lower, ex.robot.upper]).all()  # at the stroke's end


def test_gains_only_the_tight_bound_certifies_are_kept() -> None:
    """On scara.urdf over 0.3 s with tau_M = 2.5 N.m on j1, the analytic bound of j1's
    feedforward (1.91 N.m) plus a feedback of 1 N.m exceeds the limit, the tight one (1.03 N.m
    plus the same feedback) does not: the
    gains are certified (by ``certify --method tight``, which writes such files with --design)
    and compare keeps them, reporting the tight certificate's bound, instead of designing
    smaller ones and saying the experiment's are not certified."""
    robot = bt.load_urdf(DATA / "scara.urdf", effort_limit={"j1": 2.5})
    base = bt.default_experiment(bt.load_urdf(DATA / "scara.urdf"), duration=0.3)
    g = base.gains
    kp, kd = g.kp.copy(), g.kd.copy()
    kp[0], kd[0] = 0.5 * 2.0 / np.pi, 0.5 * 2.0 / np.pi  # (k_p + k_d) p = 1 N.m on j1
    gains = bt.Gains.for_robot(robot, kp=kp, kd=kd, ke=g.ke, kxi=g.kxi, u=g.u)
    ex = replace(base, robot=robot, gains=gains, margin=0.0)
    analytic = bt.certify(ex.controller(), ex.trajectory, ex.duration)
    assert not analytic.certified and analytic.failing == ["j1"]
    notes: list[str] = []
    result = compare(ex, offsets=(0.01,), note=notes.append)
    assert result.gains_source == "experiment"
    # the user is told before the search, which may take its whole time limit
    assert notes == [f"the analytic bound does not certify {ex.name}'s gains: searching the "
                     "tight bound (certify --method tight, up to 60 s)"]
    bounded = result.contenders[0]
    np.testing.assert_array_equal(bounded.controller.gains.kp, kp)
    assert bounded.bound[0] < 2.5 < analytic.joints[0].bound
    assert "gains the experiment's (certified)" in result.markdown()
