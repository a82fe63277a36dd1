"""Dry (Coulomb) friction from ``<dynamics friction>``: read, applied by the plant, compensated.

The independent plant model is a rotor about the vertical axis (no gravity torque) of inertia
I = 0.5 kg.m^2 with ideal Coulomb friction F_c sign(v): under a constant torque tau > F_c from
rest it accelerates at (tau - F_c) / I; coasting from v0 it stops at t* = I v0 / F_c after
turning I v0^2 / (2 F_c). boundtrack's smooth model F_c tanh(v / v_s) must agree with it to
within v_s-sized terms (derived in each test), and it creeps at v_s atanh(tau / F_c) where the
ideal model sticks (its stated weakness, checked exactly).
"""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.model.dynamics import forward_dynamics, plant_friction
from boundtrack.sim.batch import BatchMember, simulate_batch
from boundtrack.sim.sampled import simulate_sampled

INERTIA = 0.5  # [kg.m^2] about the joint axis
FC = 2.0  # [N.m]
ROTOR = f"""<?xml version="1.0"?>
<robot name="rotor">
  <link name="base"/>
  <link name="disc">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="{INERTIA}"/>
    </inertial>
  </link>
  <joint name="spin" type="revolute">
    <parent link="base"/>
    <child link="disc"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1000" upper="1000" effort="50" velocity="100"/>
    <dynamics damping="0.0" friction="{FC}"/>
  </joint>
</robot>
"""


class Constant(bt.TrackingController):
    """Applies a constant torque (the plant is what is under test)."""

    level = 0.0

    def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
        return np.full(self.robot.nv, self.level)


@pytest.fixture
def rotor(tmp_path) -> bt.Robot:
    path = tmp_path / "rotor.urdf"
    path.write_text(ROTOR)
    return bt.load_urdf(path)


def _push(robot: bt.Robot, level: float, duration: float, v0: float = 0.0) -> bt.Run:
    ctrl = Constant(robot, bt.Gains.for_robot(robot, kp=1.0, kd=1.0), "atan")
    ctrl.level = level
    still = bt.Sinusoid(center=[0.0], amplitude=[0.0], omega=[1.0])
    return simulate_sampled(ctrl, still, duration, rate=1000.0, substeps=4, v0=[v0])


def test_the_urdf_friction_is_read_and_overridable(rotor, tmp_path) -> None:
    np.testing.assert_array_equal(rotor.coulomb, [FC])
    assert rotor.has_coulomb and "f_c = 2 N.m" in rotor.describe()
    path = tmp_path / "rotor.urdf"
    assert bt.load_urdf(path, coulomb=0.5).coulomb[0] == 0.5
    assert bt.load_urdf(path, coulomb={"spin": 0.0}).has_coulomb is False
    with pytest.raises(bt.ModelError, match="spin"):
        bt.load_urdf(path, coulomb={"spin": float("nan")})


def test_the_plant_friction_is_the_smooth_coulomb_law(rotor) -> None:
    vs = rotor.coulomb_velocity
    for v in (-3.0, -vs, 0.0, 0.3 * vs, 5.0):
        expected = FC * np.tanh(v / vs)
        assert plant_friction(rotor, np.array([v]))[0] == pytest.approx(expected, rel=1e-15)
    # forward dynamics subtract it: (tau - F_c tanh(v / v_s)) / I
    a = forward_dynamics(rotor, np.zeros(1), np.array([1.0]), np.array([5.0]))
    assert a[0] == pytest.approx((5.0 - FC * np.tanh(1.0 / vs)) / INERTIA, rel=1e-12)


def test_a_torque_above_friction_accelerates_at_the_ideal_rate(rotor) -> None:
    tau = 3.0 * FC
    run = _push(rotor, tau, 1.0)
    t, v = run.t, run.v[:, 0]
    ideal = (tau - FC) / INERTIA * t
    # the smooth law lags the ideal one only while |v| ~ v_s: a velocity excess below v_s
    assert np.max(np.abs(v - ideal)) < rotor.coulomb_velocity


def test_coasting_stops_where_ideal_coulomb_friction_stops(rotor) -> None:
    v0 = 2.0  # [rad/s]
    run = _push(rotor, 0.0, 1.0, v0=v0)
    t_stop = INERTIA * v0 / FC  # 0.5 s
    angle = INERTIA * v0**2 / (2 * FC)  # 0.5 rad
    k = int(np.searchsorted(run.t, t_stop + 0.05))
    assert abs(run.v[k, 0]) < 1e-3 * v0
    assert run.q[-1, 0] == pytest.approx(angle, abs=0.01 * angle)
    before = int(np.searchsorted(run.t, 0.5 * t_stop))
    assert run.v[before, 0] == pytest.approx(v0 - FC / INERTIA * run.t[before], abs=1e-6)


def test_below_friction_the_smooth_model_creeps_at_its_stated_speed(rotor) -> None:
    tau = 0.5 * FC
    run = _push(rotor, tau, 0.5)
    creep = rotor.coulomb_velocity * np.arctanh(tau / FC)
    assert run.v[-1, 0] == pytest.approx(creep, rel=1e-6)


def test_compensation_adds_the_believed_friction_to_the_feedforward(rotor) -> None:
    g = bt.Gains.for_robot(rotor, kp=1.0, kd=1.0)
    plain = bt.make_controller("msc", rotor, g)
    comp = bt.TrackingController(rotor, g, "atan", "msc", compensate_coulomb=True)
    q, e, xi = np.zeros(1), np.zeros(1), np.zeros(1)
    vd, ad = np.array([0.7]), np.zeros(1)
    extra = comp.torque(q, e, xi, vd, ad) - plain.torque(q, e, xi, vd, ad)
    assert extra[0] == pytest.approx(FC * np.tanh(0.7 / rotor.coulomb_velocity), rel=1e-14)
    # every simulator records it: the sampled tick against controller.torque
    tr = bt.Sinusoid(center=[0.0], amplitude=[0.5], omega=[2.0])
    run = simulate_sampled(comp, tr, 0.05)
    _, vds, ads = tr.evaluate_many(run.t)
    for k in range(run.t.size):
        np.testing.assert_allclose(run.tau[k], comp.torque(run.q[k], run.e[k], run.xi[k],
                                                           vds[k], ads[k]), rtol=1e-12)


def _rotor_file(tmp_path, extra: str = "") -> str:
    """An experiment file for the rotor with explicit gains (so the switch changes only the
    feedforward) and ``extra`` top-level lines."""
    (tmp_path / "rotor.urdf").write_text(ROTOR)
    path = tmp_path / "rotor.toml"
    path.write_text(f"""{extra}
duration = 0.05
controller = "liu_zhu"
[robot]
path = "rotor.urdf"
[trajectory]
type = "sinusoid"
center = [0.0]
amplitude = [0.5]
omega = [2.0]
[gains]
kp = 3.0
kd = 1.0
u = 100.0
""")
    return str(path)


def test_an_experiment_file_switches_the_compensation_on(tmp_path) -> None:
    from boundtrack.errors import ConfigError
    from boundtrack.experiment.config import load_experiment

    plain = load_experiment(_rotor_file(tmp_path))
    comp = load_experiment(_rotor_file(tmp_path, "compensate_coulomb = true"))
    assert not plain.controller().compensate_coulomb and comp.controller().compensate_coulomb
    q, e, xi, vd, ad = np.zeros(1), np.zeros(1), np.zeros(1), np.array([0.03]), np.zeros(1)
    extra = comp.controller().torque(q, e, xi, vd, ad) - plain.controller().torque(q, e, xi, vd,
                                                                                   ad)
    assert extra[0] == pytest.approx(FC * np.tanh(0.03 / comp.robot.coulomb_velocity), rel=1e-14)
    # written and read back, the switch stays
    again = tmp_path / "again.toml"
    again.write_text(comp.to_toml(relative_to=tmp_path))
    assert load_experiment(again).compensate_coulomb
    assert "compensate_coulomb" not in plain.to_dict()
    with pytest.raises(ConfigError, match="compensate_coulomb must be true or false, got 'yes'"):
        load_experiment(_rotor_file(tmp_path, 'compensate_coulomb = "yes"'))


def test_track_compensate_coulomb_runs_the_compensating_law(tmp_path) -> None:
    import json

    from boundtrack.cli import main as cli
    from boundtrack.sim.run import load_run

    cfg = _rotor_file(tmp_path)
    out, report = tmp_path / "run.npz", tmp_path / "run.json"
    assert cli.main(["track", cfg, "--compensate-coulomb", "--out", str(out), "--json",
                     str(report), "-q"]) == 0
    assert json.loads(report.read_text())["compensate_coulomb"] is True
    run = load_run(out)
    assert run.metadata["controller"]["compensate_coulomb"] is True
    robot = bt.load_urdf(tmp_path / "rotor.urdf")
    comp = bt.TrackingController(robot, run_gains(run, robot), "atan", "liu_zhu",
                                 compensate_coulomb=True)
    tr = bt.Sinusoid(center=[0.0], amplitude=[0.5], omega=[2.0])
    _, vds, ads = tr.evaluate_many(run.t)
    for k in range(run.t.size):  # the torque applied is the compensating law's
        np.testing.assert_allclose(run.tau[k], comp.torque(run.q[k], run.e[k], run.xi[k],
                                                           vds[k], ads[k]), rtol=1e-12)


def run_gains(run: bt.Run, robot: bt.Robot) -> bt.Gains:
    g = run.metadata["controller"]["gains"]
    return bt.Gains.for_robot(robot, **{k: g[k] for k in ("kp", "kd", "ke", "kxi", "u")})


def test_default_gains_leave_room_for_the_compensated_friction(tmp_path) -> None:
    from boundtrack.analysis.certificate import certify
    from boundtrack.experiment.config import default_experiment

    (tmp_path / "rotor.urdf").write_text(ROTOR)
    robot = bt.load_urdf(tmp_path / "rotor.urdf")
    reach = {}
    for dry in (False, True):
        ex = default_experiment(robot, 2.0, compensate_coulomb=dry)
        ctrl = ex.controller()
        assert ctrl.compensate_coulomb is dry
        cert = certify(ctrl, ex.trajectory, ex.duration, margin=ex.margin)
        assert cert.certified  # the bound counts F_c when compensated, and the gains fit under it
        reach[dry] = float((ex.gains.kp + ex.gains.kd)[0])
    # the feedback gets 80 % of the room, which F_c (tanh(max |q̇d| / v_s) = 1 here) takes from
    assert reach[False] - reach[True] == pytest.approx(0.8 * FC / (np.pi / 2), rel=1e-6)


def test_the_certificate_shows_and_counts_the_compensated_friction(rotor) -> None:
    from boundtrack.analysis.certificate import certify

    g = bt.Gains.for_robot(rotor, kp=3.0, kd=1.0)
    tr = bt.Sinusoid(center=[0.0], amplitude=[0.5], omega=[2.0])  # max |q̇d| = 1 rad/s
    plain = certify(bt.TrackingController(rotor, g, "atan", "liu_zhu"), tr, 5.0)
    comp = certify(bt.TrackingController(rotor, g, "atan", "liu_zhu", compensate_coulomb=True),
                   tr, 5.0)
    dry = FC * np.tanh(comp.trajectory_bounds.qd_abs[0] / rotor.coulomb_velocity)
    assert comp.joints[0].coulomb_term == pytest.approx(dry, rel=1e-12)
    assert plain.joints[0].coulomb_term == 0.0
    for key in ("eq16", "bound"):  # the same gains: only the compensated friction is added
        diff = getattr(comp.joints[0], key) - getattr(plain.joints[0], key)
        assert diff == pytest.approx(dry, rel=1e-9)
    assert comp.joints[0].bound <= comp.joints[0].eq16
    assert "F_c" in comp.table().splitlines()[0] and "F_c" not in plain.table().splitlines()[0]


def _stiff_rotor(tmp_path, fc: float) -> bt.Robot:
    path = tmp_path / "stiff.urdf"
    path.write_text(ROTOR.replace(f'friction="{FC}"', f'friction="{fc:g}"'))
    return bt.load_urdf(path)


def test_huge_dry_friction_is_refused_before_the_run_naming_the_joint_and_the_fix(
        tmp_path) -> None:
    # 1e6 N.m on 0.5 kg.m^2: dt F_c / (v_s m) = 2e5 at 1 kHz. RK4 chattered at 2e3 rad/s and
    # carried the rotor 82 rad under a 10 N.m push that dry friction of 1e6 N.m holds.
    robot = _stiff_rotor(tmp_path, 1e6)
    with pytest.raises(bt.InputError, match=r"joint 'spin'.*F_c = 1e\+06 N.m.*locked_joints"):
        _push(robot, 10.0, 0.1)
    batch_members = [BatchMember(), BatchMember(plant=robot)]
    ctrl = Constant(_stiff_rotor(tmp_path, 0.0), bt.Gains.for_robot(robot, kp=1.0, kd=1.0),
                    "atan")
    still = bt.Sinusoid(center=[0.0], amplitude=[0.0], omega=[1.0])
    with pytest.raises(bt.InputError, match=r"batch member 1: .*joint 'spin'"):
        simulate_batch(ctrl, still, 0.1, batch_members, substeps=4)


def test_with_the_proposed_substeps_strong_dry_friction_holds_the_joint(tmp_path) -> None:
    # F_c = 4000 N.m: dt F_c / (v_s m) = 200 at 4 substeps (refused); the message proposes
    # ceil(200 * 4 / 2.5) = 320, where a push of half the friction creeps at
    # v_s atanh(1/2) = 5.5e-3 rad/s, the ideal model's 0: after 0.05 s q <= 2.7e-4 rad.
    fc, tau, duration = 4000.0, 2000.0, 0.05
    robot = _stiff_rotor(tmp_path, fc)
    with pytest.raises(bt.InputError, match="substeps = 320 "):
        _push(robot, tau, duration)
    ctrl = Constant(robot, bt.Gains.for_robot(robot, kp=1.0, kd=1.0), "atan")
    ctrl.level = tau
    still = bt.Sinusoid(center=[0.0], amplitude=[0.0], omega=[1.0])
    run = simulate_sampled(ctrl, still, duration, substeps=320)
    creep = robot.coulomb_velocity * np.arctanh(tau / fc)
    assert 0.0 < run.q[-1, 0] <= creep * duration
    assert run.v[-1, 0] == pytest.approx(creep, rel=1e-6)


SWEEP = """
[sweep]
name = "rotor"
batch_size = 2

[setup]
duration = 0.2
mode = "sampled"
{substeps}

[setup.robot]
path = "stiff.urdf"

[setup.trajectory]
type = "ramped_sinusoid"
offset = [0.0]
amplitude = [0.5]
omega = [2.0]

[base]
kp = [10.0]
kd = [5.0]
rate = 1000.0

[grid]
controller = ["liu_zhu", "msc"]
"""


def _rotor_sweep(tmp_path, substeps: int | None = None):  # noqa: ANN202
    from boundtrack.sweep import load_sweep

    path = tmp_path / "rotor_sweep.toml"
    path.write_text(SWEEP.format(substeps="" if substeps is None else f"substeps = {substeps}"))
    return load_sweep(path)


def test_a_sweep_refuses_dry_friction_it_cannot_integrate_before_making_its_folder(
        tmp_path) -> None:
    pytest.importorskip("pandas")
    from boundtrack.errors import ConfigError
    from boundtrack.sweep import run_sweep

    # F_c = 4000 N.m on 0.5 kg.m^2: dt F_c / (v_s m) = 800 at 1 kHz and one substep, so
    # ceil(800 / 2.5) = 320 substeps, which the message proposes in the sweep file's own key
    _stiff_rotor(tmp_path, 4000.0)
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match=r"member 0 .*joint 'spin'.*substeps = 320 \(the sweep "
                       r"file's \[setup\] substeps\).*\[setup\.robot\] locked_joints"):
        run_sweep(_rotor_sweep(tmp_path), out, workers=0, progress=False)
    assert not out.exists()  # refused before the folder was made
    done = run_sweep(_rotor_sweep(tmp_path, substeps=320), out, workers=0, progress=False)
    assert done.table["ok"].all() and len(done.table) == 2


def test_a_sweep_takes_the_substeps_an_arms_viscous_friction_needs(tmp_path) -> None:
    pytest.importorskip("pandas")
    from boundtrack.sweep import run_sweep
    from boundtrack.sweep.evaluate import context

    # f_v = 2500 N.m.s/rad on I = 0.5 kg.m^2: the pole f_v / I = 5000 1/s. One RK4 step of 1 ms
    # has dt |lambda| = 5, past RK4's stability bound 2.785 (its amplification there is 13.7);
    # an experiment's default keeps dt |lambda| <= 0.5: ceil(5000 / (0.5 * 1000)) = 10 substeps
    path = tmp_path / "stiff.urdf"
    path.write_text(ROTOR.replace(f'damping="0.0" friction="{FC}"',
                                  'damping="2500" friction="0"'))
    spec = _rotor_sweep(tmp_path)
    assert context(spec).substeps(1000.0) == 10
    assert context(spec).substeps(250.0) == 40  # 4 ms periods: 40 steps of 0.1 ms
    good = run_sweep(spec, tmp_path / "good", workers=0, progress=False, report=False)
    assert good.table["ok"].all()
    one = run_sweep(_rotor_sweep(tmp_path, substeps=1), tmp_path / "one", workers=0,
                    progress=False, report=False)
    assert not one.table["ok"].any()  # one step a period diverges, as the stability bound says


def test_a_sweep_whose_first_batch_is_refused_leaves_no_folder(tmp_path) -> None:
    pytest.importorskip("pandas")
    from boundtrack.sweep import load_sweep, run_sweep

    # F_c = 475 N.m: dt F_c / (v_s m) = 95 on the nominal 0.5 kg.m^2 (allowed, at most 100), 119
    # on the plant whose inertia is 20 % lower: the members' own check refuses it in the batch
    _stiff_rotor(tmp_path, 475.0)
    path = tmp_path / "rotor_sweep.toml"
    path.write_text(SWEEP.format(substeps="").replace(
        "rate = 1000.0", "rate = 1000.0\nmass_error = -0.2\ninertia_error = -0.2"))
    out = tmp_path / "out"
    with pytest.raises(bt.InputError, match=r"batch member 0: .*joint 'spin'.*= 119 "):
        run_sweep(load_sweep(path), out, workers=0, progress=False)
    assert not out.exists()
    out.mkdir()  # a folder the user made is kept, empty as it was
    with pytest.raises(bt.InputError, match="batch member 0"):
        run_sweep(load_sweep(path), out, workers=0, progress=False)
    assert out.is_dir() and not any(out.iterdir())


def test_a_joint_sticking_too_stiffly_for_rk4_creeps_at_its_stated_speed(tmp_path) -> None:
    # F_c = 400 N.m: dt F_c / (v_s m) = 20 at 4 substeps, past RK4's stability bound 2.785 (it
    # chattered) yet under the refusal's 100. Pushed at half its friction from rest the rotor
    # creeps at v_s atanh(1/2) (the smooth model's steady state, a zero of its right-hand side)
    robot = _stiff_rotor(tmp_path, 400.0)
    run = _push(robot, 200.0, 0.5)
    creep = robot.coulomb_velocity * np.arctanh(0.5)
    assert run.v[-1, 0] == pytest.approx(creep, rel=1e-9)
    assert np.all(np.abs(run.v[:, 0]) <= creep * (1 + 1e-9))  # no chatter: it never overshoots


def _dry_arm(tmp_path, fc: float) -> bt.Robot:
    """The paper's 2-DOF arm with dry friction F_c = ``fc`` [N.m] on joint 2."""
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "models" / "direct_drive_2dof.urdf"
            ).read_text()
    assert 'damping="0.2" friction="0"' in text
    path = tmp_path / "dry_2dof.urdf"
    path.write_text(text.replace('damping="0.2" friction="0"',
                                 f'damping="0.2" friction="{fc:g}"'))
    return bt.load_urdf(path)


def test_near_sticking_the_default_substeps_agree_with_rk4_substeps_that_follow_the_friction(
        tmp_path) -> None:
    # joint 2 (effective inertia ~0.1 kg.m^2) with F_c = 24 N.m: dt F_c / (v_s m) ~ 24 at one
    # substep of 1 ms, as the xArm7's last joint at its 30. At 40 substeps (0.6) plain RK4
    # follows the friction; at one, the periods near sticking are taken by ROS2: the two agree
    robot = _dry_arm(tmp_path, 24.0)
    gains = bt.Gains.for_robot(robot, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2])
    ctrl = bt.make_controller("liu_zhu", robot, gains)
    tr = bt.paper_trajectory()
    coarse = simulate_sampled(ctrl, tr, 1.0, substeps=1)
    fine = simulate_sampled(ctrl, tr, 1.0, substeps=40)
    assert np.abs(fine.v[:, 1]).min() < 0.03  # joint 2 does come near sticking
    assert np.abs(coarse.q - fine.q).max() < 1e-5
    assert np.abs(coarse.v - fine.v).max() < 1e-3


def test_a_member_near_sticking_gives_the_same_numbers_in_a_batch_as_alone(tmp_path) -> None:
    robot = _dry_arm(tmp_path, 24.0)
    gains = bt.Gains.for_robot(robot, kp=[4.5, 4.0], kd=[1.5, 0.5], ke=[3, 2], kxi=[3, 2])
    ctrl = bt.make_controller("liu_zhu", robot, gains)
    tr = bt.paper_trajectory()
    nominal = bt.load_robot("direct_drive_2dof")
    batch = simulate_batch(ctrl, tr, 0.3, [BatchMember(), BatchMember(plant=nominal),
                                           BatchMember(q0=[0.1, -0.1])], substeps=1)
    alone = [simulate_sampled(ctrl, tr, 0.3, substeps=1),
             simulate_sampled(ctrl, tr, 0.3, substeps=1, plant=nominal),
             simulate_sampled(ctrl, tr, 0.3, substeps=1, q0=[0.1, -0.1])]
    for i, run in enumerate(alone):
        np.testing.assert_array_equal(batch.run(i).q, run.q)
        np.testing.assert_array_equal(batch.run(i).v, run.v)


def test_a_period_near_sticking_beside_a_fast_joint_raises_no_warning(tmp_path) -> None:
    # joint 1 spins at 20 rad/s = 2000 v_s while joint 2 sticks: the friction's slope there,
    # F_c sech^2(v / v_s) / v_s, must come out 0, not from cosh(2000) = inf (an overflow
    # warning on every such period)
    import warnings

    robot = _dry_arm(tmp_path, 24.0)
    ctrl = Constant(robot, bt.Gains.for_robot(robot, kp=1.0, kd=1.0), "atan")
    still = bt.Sinusoid(center=[0.0, 0.0], amplitude=[0.0, 0.0], omega=[1.0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = simulate_sampled(ctrl, still, 0.01, substeps=1, v0=[20.0, 0.0])
    assert np.isfinite(run.v).all() and abs(run.v[-1, 0]) > 10.0
