"""The tight feedforward bound (analysis.tight) and ``certify --method tight``.

Soundness: no (configuration, time) point, sampled uniformly over the region and densely around
the maxima the search reports, has a feedforward torque above the certified bound (Pinocchio's
RNEA at each point). Exactness: on the paper's 2-DOF arm the bound equals the maxima of the
printed closed forms of M, C and G (maximized over q1 in closed form, over q2 and t on a grid
refined by golden-section search), independently of Pinocchio.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.analysis.certificate import bound_feedforward, certify, design_gains
from boundtrack.analysis.tight import feedforward_at, region_box, tight_feedforward_bound
from boundtrack.cli.main import main
from boundtrack.experiment.config import load_experiment

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# --------------------------------------------------------------------------------------------
# the 2-DOF arm: the printed closed forms (Section 5 of the paper; tests/test_dynamics.py checks
# that the URDF matches them)
# --------------------------------------------------------------------------------------------

P1, P2, P3 = 3.3, 0.11, 0.12  # M = [[P1 + 2 P3 c2, P2 + P3 c2], [P2 + P3 c2, P2]] [kg.m^2]
G1, G2 = 48.02, 1.96  # G = [G1 s1 + G2 s12, G2 s12] [N.m]
FV = (2.5, 0.2)  # viscous friction [N.m.s/rad]


def closed_form_max(traj: bt.Trajectory, duration: float, joint: int, t: np.ndarray,
                    c2: np.ndarray, s2: np.ndarray, gravity: bool = True) -> np.ndarray:
    """max over q1 of |tau_joint| at times t (T,) and angles q2 (given by cos, sin (Q,)): the
    part that does not depend on q1 plus the amplitude of the sinusoid of q1 gravity makes
    (without ``gravity``: of |tau_joint - G_joint|, which does not depend on q1)."""
    _, v, a = traj.evaluate_many(t)
    v1, v2, a1, a2 = v[:, :1], v[:, 1:], a[:, :1], a[:, 1:]
    if joint == 0:
        rest = ((P1 + 2 * P3 * c2) * a1 + (P2 + P3 * c2) * a2
                - P3 * s2 * (2 * v1 * v2 + v2**2) + FV[0] * v1)
        amp = np.hypot(G1 + G2 * c2, G2 * s2)  # G1 sin q1 + G2 sin(q1 + q2)
    else:
        rest = (P2 + P3 * c2) * a1 + P2 * a2 + P3 * s2 * v1**2 + FV[1] * v2
        amp = np.full_like(c2, G2)
    return np.abs(rest) + (amp if gravity else 0.0)


def printed_maxima(traj: bt.Trajectory, duration: float, gravity: bool = True) -> np.ndarray:
    """Per joint, max over q and t in [0, duration] of |M q̈d + C q̇d + G + F_v q̇d| (without
    ``gravity``: of |M q̈d + C q̇d + F_v q̇d|) from the printed forms: a grid of (t, q2), then
    golden-section refinement around its best cells."""
    out = np.zeros(2)
    t = np.linspace(0.0, duration, 4001)
    q2 = np.linspace(-np.pi, np.pi, 2001)
    for j in range(2):
        vals = closed_form_max(traj, duration, j, t, np.cos(q2), np.sin(q2), gravity)
        best = 0.0
        for flat in np.argsort(vals, axis=None)[-20:]:
            it, iq = np.unravel_index(flat, vals.shape)
            lo = np.array([t[max(it - 1, 0)], q2[max(iq - 1, 0)]])
            hi = np.array([t[min(it + 1, t.size - 1)], q2[min(iq + 1, q2.size - 1)]])
            best = max(best, _refine(traj, duration, j, lo, hi, gravity))
        out[j] = max(best, vals.max())
    return out


def _refine(traj: bt.Trajectory, duration: float, j: int, lo: np.ndarray, hi: np.ndarray,
            gravity: bool = True) -> float:
    """Coordinate-wise golden-section ascent in the cell [lo, hi] of (t, q2)."""
    def f(x: np.ndarray) -> float:
        return float(closed_form_max(traj, duration, j, np.array([x[0]]), np.cos(x[1:2]),
                                     np.sin(x[1:2]), gravity)[0, 0])

    x = 0.5 * (lo + hi)
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(6):
        for k in range(2):
            a, b = lo[k], hi[k]
            for _ in range(60):
                c, d = b - ratio * (b - a), a + ratio * (b - a)
                xc, xd = x.copy(), x.copy()
                xc[k], xd[k] = c, d
                if f(xc) > f(xd):
                    b = d
                else:
                    a = c
            x[k] = 0.5 * (a + b)
    return f(x)


def test_two_dof_bound_equals_the_printed_closed_form_maxima(arm2: bt.Robot,
                                                            paper_gains: bt.Gains) -> None:
    traj = bt.paper_trajectory()
    exact = printed_maxima(traj, 10.0)
    tb = tight_feedforward_bound(arm2, traj, 10.0, rtol=1e-8)
    assert tb.converged.all()
    np.testing.assert_allclose(tb.bound, exact, rtol=1e-6)
    np.testing.assert_allclose(tb.attained, exact, rtol=1e-6)
    # the certificate built on it, as certify --method tight gives it (the search is cheap on
    # this arm, so it is tightened down to 1e-6 by itself while the searches fit in a tenth of
    # the time limit: 600 s, since a tenth of the default 60 s is too little on a machine
    # shared with other jobs)
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    cert = certify(ctrl, traj, 10.0, method="tight", time_limit=600.0)
    assert cert.tight.rtol <= 1e-6
    fb = (ctrl.gains.kp + ctrl.gains.kd) * ctrl.saturation.p
    np.testing.assert_allclose([j.bound for j in cert.joints], exact + fb, rtol=1e-6)


# --------------------------------------------------------------------------------------------
# soundness: >= 1e5 sampled points per joint, none above the bound
# --------------------------------------------------------------------------------------------

SAMPLES = 100_000


def sampled_maxima(robot: bt.Robot, traj: bt.Trajectory, duration: float, tb, *,
                   within_limits: bool, coulomb: bool, seed: int = 0) -> np.ndarray:
    """Per joint, the largest |feedforward_i| over SAMPLES points: half uniform over the region
    and [0, duration], half around each joint's reported best point (scales 1e-4..0.3)."""
    rng = np.random.default_rng(seed)
    lo, hi = region_box(robot, within_limits)
    lo, hi = np.append(lo, 0.0), np.append(hi, duration)
    n = robot.nv
    worst = np.zeros(n)
    uniform = rng.uniform(lo, hi, size=(SAMPLES // 2, n + 1))
    worst = np.max(np.abs(feedforward_at(robot, traj, uniform, coulomb)), axis=0)
    for i in range(n):
        centre = np.append(tb.where_q[i], tb.where_t[i])
        scale = 10.0 ** rng.uniform(-4, np.log10(0.3), size=(SAMPLES // 2, 1))
        z = np.clip(centre + scale * rng.standard_normal((SAMPLES // 2, n + 1)), lo, hi)
        worst[i] = max(worst[i], np.max(np.abs(feedforward_at(robot, traj, z, coulomb)[:, i])))
    return worst


def check_sound(robot: bt.Robot, traj: bt.Trajectory, duration: float, *,
                within_limits: bool = False, coulomb: bool = False, time_limit: float = 5.0
                ) -> None:
    tb = tight_feedforward_bound(robot, traj, duration, within_limits=within_limits,
                                 coulomb=coulomb, time_limit=time_limit)
    seen = sampled_maxima(robot, traj, duration, tb, within_limits=within_limits,
                          coulomb=coulomb)
    assert np.all(seen <= tb.bound), (robot.joint_names, seen, tb.bound)
    assert np.all(tb.attained <= tb.bound)
    # the best attained values are values the arm reaches, at the points reported
    z = np.column_stack((tb.where_q, tb.where_t))
    at = np.abs(feedforward_at(robot, traj, z, coulomb))[np.arange(robot.nv), np.arange(robot.nv)]
    np.testing.assert_allclose(at, tb.attained, rtol=1e-12, atol=1e-12)


def random_tree_urdf(seed: int, prismatic: bool) -> str:
    """A 6-joint tree with random masses, lever arms and inertias: a vertical root, a chain of
    two parallel axes on one branch (the search's cumulative angles), and a second branch."""
    rng = np.random.default_rng(seed)
    joints = [  # name, parent link, axis
        ("j1", "base", "0 0 1"), ("j2", "l1", "0 1 0"), ("j3", "l2", "0 1 0"),
        ("j4", "l3", "1 0 0"), ("j5", "l1", "1 0 0"), ("j6", "l5", "0 0 1"),
    ]
    parts = [f'<robot name="tree_{seed}">', '<link name="base"/>']
    for k, (name, parent, axis) in enumerate(joints):
        kind = "prismatic" if prismatic and name == "j6" else "revolute"
        lim = ('lower="-0.2" upper="0.3"' if kind == "prismatic"
               else 'lower="-3.14159" upper="3.14159"')
        xyz = " ".join(f"{x:.4f}" for x in rng.uniform(-0.3, 0.3, 3))
        com = " ".join(f"{x:.4f}" for x in rng.uniform(-0.2, 0.2, 3))
        m = rng.uniform(0.5, 4.0)
        a, b, c = rng.uniform(0.05, 0.4, 3)  # a box's sides [m]
        d = m / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
        parts += [
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="l{k + 1}"/><origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>'
            f'<limit {lim} effort="200" velocity="5"/><dynamics damping="0.3"/></joint>',
            f'<link name="l{k + 1}"><inertial><origin xyz="{com}" rpy="0.1 0.2 0.3"/>'
            f'<mass value="{m:.4f}"/><inertia ixx="{d[0]:.5f}" ixy="0" ixz="0" '
            f'iyy="{d[1]:.5f}" iyz="0" izz="{d[2]:.5f}"/></inertial></link>',
        ]
    parts.append("</robot>")
    return "\n".join(parts)


def box_bounds_hold(robot: bt.Robot, traj: bt.Trajectory, duration: float, *,
                    within_limits: bool = False, boxes: int = 300, per_box: int = 64,
                    seed: int = 0) -> None:
    """Each box's upper bound (the smallest of the four of the module doc) and the Fourier disc
    alone are >= |tau_i| at points sampled inside the box, and the lower bound is a value
    reached, on random boxes of sizes from 1e-5 to the whole region."""
    from boundtrack.analysis.boxes import Problem

    rng = np.random.default_rng(seed)
    prob = Problem(robot, traj, duration, within_limits, False)
    n = robot.nv
    lo, hi = prob.lo, prob.hi
    width = (hi - lo) * 10.0 ** rng.uniform(-5, 0, size=(boxes, n + 1)) / 2
    zc = rng.uniform(lo + width, hi - width)
    zw = width
    joint = rng.integers(0, n, size=boxes)
    low, up, _, _ = prob.bounds(zc, zw, joint)
    tc, h = zc[:, n], zw[:, n]
    _, v, a = traj.evaluate_many(tc)
    jerk = traj.jerk_many(tc) if prob.second_order_t else None
    sv, sa, sj, _ = prob.sups(tc, h, v, a, jerk)
    disc = prob.disc_bound(zc, zw, joint, v, a, sv, sa, sj)[0] if prob.curv.modes else None
    for b in range(boxes):
        pts = zc[b] + zw[b] * rng.uniform(-1, 1, size=(per_box, n + 1))
        pts = np.vstack((pts, zc[b]))
        seen = np.max(np.abs(feedforward_at(robot, traj, prob.to_q(pts))[:, joint[b]]))
        assert seen <= up[b], (b, joint[b], seen, up[b], zw[b])
        if disc is not None:
            assert seen <= disc[b], (b, joint[b], seen, disc[b], zw[b])
        assert low[b] <= seen * (1 + 1e-9) + 1e-9


def test_box_bounds_hold_on_ur5_panda_and_a_tree(tmp_path: Path) -> None:
    for name in ("ur5", "panda"):
        ex = load_experiment(EXAMPLES / f"{name}.toml")
        box_bounds_hold(ex.robot, ex.trajectory, ex.duration, within_limits=ex.within_limits)
    path = tmp_path / "tree.urdf"
    path.write_text(random_tree_urdf(2, False))
    robot = bt.load_robot(path)
    box_bounds_hold(robot, tree_trajectory(), 4.0)


def tree_trajectory() -> bt.RampedSinusoid:
    return bt.RampedSinusoid(offset=np.zeros(6), ramp=np.full(6, 0.3),
                             amplitude=np.array([0.5, 0.8, 0.6, 0.4, 0.7, 0.05]),
                             omega=np.array([1.0, 1.5, 2.0, 1.2, 0.8, 1.1]),
                             rate=np.full(6, 2.0))


def test_sound_on_the_two_dof_arm(arm2: bt.Robot) -> None:
    check_sound(arm2, bt.paper_trajectory(), 10.0)


@pytest.mark.parametrize("seed,prismatic", [(0, False), (1, True)])
def test_sound_on_a_random_tree(tmp_path: Path, seed: int, prismatic: bool) -> None:
    path = tmp_path / "tree.urdf"
    path.write_text(random_tree_urdf(seed, prismatic))
    robot = bt.load_robot(path)
    check_sound(robot, tree_trajectory(), 4.0, time_limit=2.0)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_sound_on_the_example_arms_short_search(name: str) -> None:
    """A short search (its bound is guaranteed whatever the budget; looser, not wrong)."""
    ex = load_experiment(EXAMPLES / f"{name}.toml")
    check_sound(ex.robot, ex.trajectory, ex.duration, within_limits=ex.within_limits,
                time_limit=2.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda", "paper_2dof"])
def test_sound_on_the_example_arms_full_search(name: str) -> None:
    ex = load_experiment(EXAMPLES / f"{name}.toml")
    check_sound(ex.robot, ex.trajectory, ex.duration, within_limits=ex.within_limits,
                time_limit=60.0)


def test_sound_with_dry_friction_compensated(arm2: bt.Robot) -> None:
    robot = bt.load_robot("direct_drive_2dof", coulomb=[3.0, 0.5])
    check_sound(robot, bt.paper_trajectory(), 10.0, coulomb=True)
    # and the analytic bound counts it too
    plain = bound_feedforward(robot, bt.paper_trajectory(), 10.0)
    dry = bound_feedforward(robot, bt.paper_trajectory(), 10.0, coulomb=True)
    assert np.all(dry.value > plain.value)


# --------------------------------------------------------------------------------------------
# the certificate and the gain design on it
# --------------------------------------------------------------------------------------------


def test_tight_certificate_never_above_the_analytic_one(arm2: bt.Robot,
                                                        paper_gains: bt.Gains) -> None:
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    traj = bt.paper_trajectory()
    loose = certify(ctrl, traj, 10.0)
    tight = certify(ctrl, traj, 10.0, method="tight")
    for a, b in zip(loose.joints, tight.joints):
        assert b.bound <= a.bound
    assert tight.tight is not None and loose.tight is None
    assert "tight bound" in tight.method


def test_design_on_the_tight_bound_gives_larger_certified_gains(arm2: bt.Robot,
                                                                paper_gains: bt.Gains) -> None:
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    traj = bt.paper_trajectory()
    fw = bound_feedforward(arm2, traj, 10.0, method="tight", rtol=1e-6)
    loose = design_gains(ctrl, traj, 10.0, margin=0.05)
    gains = design_gains(ctrl, traj, 10.0, margin=0.05, feedforward=fw)
    assert np.all(gains.kp > loose.kp) and np.all(gains.kd > loose.kd)
    designed = bt.make_controller("liu_zhu", arm2, gains)
    cert = certify(designed, traj, 10.0, margin=0.05, feedforward=fw)
    assert cert.certified
    # on the room recovered exactly: (1 - margin) tau_M = feedforward bound + (kp + kd) p
    p = ctrl.saturation.p
    np.testing.assert_allclose(fw.value + (gains.kp + gains.kd) * p, 0.95 * arm2.effort_limit,
                               rtol=1e-8)


def test_unknown_method_is_refused(arm2: bt.Robot) -> None:
    with pytest.raises(bt.InputError, match="analytic, tight"):
        bound_feedforward(arm2, bt.paper_trajectory(), 10.0, method="exact")


def test_cli_certify_method_tight_reports_attained_values(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cert.json"
    assert main(["certify", str(EXAMPLES / "paper_2dof.toml"), "--method", "tight",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "tight bound" in text and "attained" in text and "ratio" in text
    doc = json.loads(out.read_text())
    assert doc["method"].startswith("tight bound")
    rows = doc["tight"]["joints"]
    assert [r["joint"] for r in rows] == ["joint1", "joint2"]
    for r, j in zip(rows, doc["joints"]):
        assert r["attained"] <= r["bound"] and r["ratio"] >= 1.0
        assert j["feedforward"] <= r["bound"]


def test_cli_certify_tight_shows_its_progress_unless_asked_not_to(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """In a pipe (no terminal) the search says when it starts and ends, on stderr; the ratios
    it reports meanwhile are those of bounds it holds (>= 1, the last one the search's own)."""
    from boundtrack.analysis import certificate

    seen: list[tuple[float, float]] = []
    real = certificate.bound_feedforward

    def spy(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        user = kwargs.get("progress")

        def both(seconds: float, ratio: float) -> None:
            seen.append((seconds, ratio))
            user(seconds, ratio)
        if user is not None:
            kwargs["progress"] = both
        return real(*args, **kwargs)

    monkeypatch.setattr("boundtrack.cli.certify.bound_feedforward", spy)
    ur5 = str(EXAMPLES / "ur5.toml")
    assert main(["certify", ur5, "--method", "tight", "--time-limit", "2"]) == 0
    err = capsys.readouterr().err
    assert "tight bound: started: 2 s" in err and "tight bound: finished in" in err
    assert seen and all(r >= 1.0 for _, r in seen)
    assert [s for s, _ in seen] == sorted(s for s, _ in seen)
    for quiet in (["--no-progress"], ["-q"]):
        assert main(["certify", ur5, "--method", "tight", "--time-limit", "1", *quiet]) == 0
        assert "tight bound:" not in capsys.readouterr().err


def test_cli_certify_unknown_method(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["certify", str(EXAMPLES / "paper_2dof.toml"), "--method", "exact"])
    assert stop.value.code == 2
    assert "choose from 'analytic', 'tight'" in capsys.readouterr().err
    assert main(["certify", str(EXAMPLES / "paper_2dof.toml"), "--method", "tight",
                 "--time-limit", "-1"]) == 2
    assert "--time-limit [s] must be a positive finite number, got -1.0" in capsys.readouterr().err


def test_tight_bound_repr_is_one_short_line() -> None:
    from boundtrack.analysis.tight import TightBound

    tb = TightBound(bound=np.array([97.3, 6.0]), attained=np.array([97.3, 5.0]),
                    where_q=np.zeros((2, 2)), where_t=np.zeros(2),
                    converged=np.array([True, False]), boxes=120, seconds=1.5, rtol=0.02,
                    region="all configurations", scale=np.array([110.0, 8.0]))
    assert repr(tb) == ("TightBound(all configurations, bound=[97.3, 6], attained=[97.3, 5] "
                        "[N.m or N], worst ratio 1.2 (joint 2), converged: not joints 2, "
                        "120 boxes in 1.5 s)")


@pytest.mark.parametrize("limit", [float("nan"), 0.0, -1.0, float("inf")])
def test_a_time_limit_that_is_not_a_positive_number_is_refused(arm2: bt.Robot,
                                                               paper_gains: bt.Gains,
                                                               limit: float) -> None:
    """certify and bound_feedforward, like certify --time-limit, refuse a NaN, zero, negative
    or infinite time limit, which would otherwise stop the search before it starts (or never)
    without a word."""
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    with pytest.raises(bt.InputError, match=r"time_limit \[s\] must be a positive"):
        certify(ctrl, bt.paper_trajectory(), 10.0, method="tight", time_limit=limit)
    with pytest.raises(bt.InputError, match=r"time_limit \[s\] must be a positive"):
        bound_feedforward(arm2, bt.paper_trajectory(), 10.0, method="tight", time_limit=limit)


def test_a_small_time_limit_starts_one_round_of_local_searches(arm2: bt.Robot,
                                                               monkeypatch) -> None:
    """Before the branch and bound the search runs up to STARTS rounds of local searches (0.3 s
    a round on the UR5, 1.2 s on the Panda, so all of them would take a limit of 1 s several
    times over): with a time limit far below them it starts only the first (then one more at
    the end), and the bound stays guaranteed (checked against the printed closed form)."""
    from boundtrack.analysis import tight

    calls = []
    real = tight._best_points
    monkeypatch.setattr(tight, "_best_points", lambda *a: calls.append(1) or real(*a))
    traj = bt.paper_trajectory()
    tb = tight_feedforward_bound(arm2, traj, 10.0, time_limit=1e-3)
    assert len(calls) == 2  # the first round, and the last local searches from the best points
    assert np.all(tb.bound >= printed_maxima(traj, 10.0) * (1 - 1e-9))
    calls.clear()
    tight_feedforward_bound(arm2, traj, 10.0, time_limit=1e6, max_boxes=1)
    assert len(calls) == tight.STARTS + 1  # a limit that leaves time: every round
