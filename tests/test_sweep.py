"""Sweeps: sweep files, members, perturbed plants, encoder, scores, resume, local and Dask runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest

import boundtrack as bt
from boundtrack.analysis.certificate import certify
from boundtrack.errors import ConfigError, InputError, UnknownNameError
from boundtrack.model.dynamics import gravity, mass_matrix
from boundtrack.paper import study as paper
from boundtrack.sim.sampled import simulate_sampled
from boundtrack.sweep import Encoder, load_sweep, member_factory, parse_sweep, run_sweep
from boundtrack.sweep.evaluate import batchable, certificate, context, evaluate_member
from boundtrack.sweep.perturb import perturbed_robot
from boundtrack.sweep.store import SweepStore

ROOT = Path(__file__).resolve().parent.parent

SMALL = """
[sweep]
name = "small"
samples = 3
seed = 11
batch_size = 2

[setup]
robot = {{ name = "direct_drive_2dof" }}
duration = {duration}

[base]
kp = [4.5, 4.0]
kd = [1.5, 0.5]
kxi = "ke"

[base.liu_zhu]
ke = [3.0, 2.0]

[grid]
controller = ["liu_zhu", "msc"]

[random]
mass_error = {{ uniform = [-0.2, 0.2] }}
encoder_counts = {{ choice = [4096, 65536] }}
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def spec_of(text: str, path: str = "test.toml") -> bt.sweep.SweepSpec:
    import tomllib

    return parse_sweep(tomllib.loads(textwrap.dedent(text)), path=path)


def small(duration: float = 1.0, **extra: str) -> str:
    """SMALL with lines added to sections; sub-tables ("[grid.ke]" ...) go at the end."""
    text = SMALL.format(duration=duration)
    for section, lines in extra.items():
        keys, _, tables = ("\n" + lines).partition("\n[")
        text = text.replace(f"[{section}]\n", f"[{section}]\n{keys}\n", 1)
        if tables:
            text += "\n[" + tables + "\n"
    return text


# -- sweep files ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "section, line, valid",
    [
        ("sweep", "sampels = 3", "samples"),
        ("setup", "durtion = 1.0", "duration"),
        ("base", "kq = 1.0", "kp"),
        ("grid", "mass = [0.1]", "mass_error"),
        ("random", "payload_kg = { uniform = [0, 1] }", "payload"),
    ],
)
def test_unknown_keys_are_rejected_listing_the_valid_ones(section, line, valid):
    with pytest.raises(ConfigError) as err:
        spec_of(small(**{section: line}))
    msg = str(err.value)
    assert "unknown key" in msg and repr(line.split(" = ")[0]) in msg and valid in msg


def test_unknown_section_and_report_key():
    with pytest.raises(ConfigError, match="valid keys: sweep, setup, base, grid, random, report"):
        spec_of(small() + "\n[plots]\nx = 1\n")
    with pytest.raises(ConfigError, match="valid keys: heatmap, best"):
        spec_of(small() + "\n[report]\nheat = 1\n")


@pytest.mark.parametrize(
    "text, match",
    [
        (small(random='noise = { gaussian = [0, 1] }'), "unknown distribution 'gaussian'"),
        (small(random='payload = { uniform = [2, 1] }'), "needs lo < hi"),
        (small(random='inertia_error = { uniform = [-1.5, 0.2] }'), "must be > -1"),
        (small(grid='"kp_scale" = []'), "non-empty list"),
        (small(setup='mode = "continuous"'), "needs \\[setup\\] mode = \"sampled\""),
        (small(setup='trajectory = { type = "spiral" }'), "unknown trajectory type 'spiral'"),
        (small(setup='model_error = "both"'), "unknown model_error side 'both'"),
        (small().replace("samples = 3", "samples = 2").split("[random]")[0], "nothing is random"),
    ],
)
def test_bad_values_are_rejected_with_the_fix(text, match):
    with pytest.raises(InputError, match=match):
        spec_of(text)


def test_gain_errors_name_the_member_the_joint_and_the_fix():
    # an error gain below 1 on one joint, found when the members are built
    spec = spec_of(small(grid="[grid.ke]\njoint2 = [2.0, 0.5]").replace(
        'controller = ["liu_zhu", "msc"]', ""))
    msg = r"member 3 \(ke.joint2 = 0.5, .*\): ke.joint2 = 0.5 1/rad; the error gain K_e must be"
    with pytest.raises(ConfigError, match=msg):
        member_factory(spec).all()
    # msc fixes K_e = K_xi = 1: a K_e axis on it names the controller and where to set K_e
    spec = spec_of(small(grid='ke = [1.0, 3.0]').replace("[base.liu_zhu]\nke = [3.0, 2.0]", ""))
    with pytest.raises(ConfigError, match=r"msc fixes the error gain K_e = 1.*\[base.liu_zhu\]"):
        member_factory(spec).all()
    # an axis on a joint the robot does not have lists its joints
    spec = spec_of(small(grid="[grid.kp]\nelbow = [1.0, 2.0]"))
    with pytest.raises(ConfigError, match="no joint 'elbow'; joints: joint1, joint2"):
        member_factory(spec)


def test_unknown_controller_lists_the_known_ones():
    with pytest.raises(UnknownNameError, match="unknown controller 'pid'; known: .*liu_zhu"):
        spec_of(small().replace('"msc"]', '"pid"]'))


# -- the keys sweep files share with experiment files ---------------------------------------------

NEW_ROBOT = 'robot = { name = "direct_drive_2dof" }'
KEYS_SWEEP = """
[sweep]
name = "keys"

[setup]
SETUP
duration = 0.2

[base]
kp = [4.5, 4.0]
kd = [1.5, 0.5]
"""


def keys_sweep(*lines: str) -> str:
    """KEYS_SWEEP with these [setup] lines, and the robot table unless a line gives the robot."""
    if not any(line.startswith("robot") for line in lines):
        lines = (NEW_ROBOT, *lines)
    return KEYS_SWEEP.replace("SETUP", "\n".join(lines))


@pytest.mark.parametrize(
    "old, new, named",
    [
        ('robot = "direct_drive_2dof"', NEW_ROBOT, "[setup.robot] name = 'direct_drive_2dof'"),
        ('simulation = "continuous"', 'mode = "continuous"', "mode"),
        ('filter_init = "steady"', 'initial = { filter = "steady" }', "[setup.initial] filter"),
        ("effort_limit = [100.0, 10.0]",
         'robot = { name = "direct_drive_2dof", effort_limit = [100.0, 10.0] }',
         "[setup.robot] effort_limit"),
        ("friction = 0.5", 'robot = { name = "direct_drive_2dof", friction = 0.5 }',
         "[setup.robot] friction"),
        ("locked_joints = {}", 'robot = { name = "direct_drive_2dof", locked_joints = {} }',
         "[setup.robot] locked_joints"),
    ],
)
def test_old_setup_keys_are_read_as_the_new_ones_with_a_warning(old, new, named):
    with pytest.warns(FutureWarning) as caught:
        old_spec = spec_of(keys_sweep(old))
    msgs = [str(w.message) for w in caught]
    assert len(msgs) == 1 and msgs[0].startswith("test.toml [setup]: ") and named in msgs[0]
    assert f"write {named}" in msgs[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new spelling warns about nothing
        new_spec = spec_of(keys_sweep(new))
    assert old_spec.setup == new_spec.setup


def test_old_effort_limit_reaches_the_loaded_robot():
    with pytest.warns(FutureWarning, match="effort_limit"):
        spec = spec_of(keys_sweep("effort_limit = [100.0, 10.0]"), path="effort.toml")
    np.testing.assert_array_equal(context(spec).robot.effort_limit, [100.0, 10.0])


def test_setup_keys_read_as_an_experiment_file_reads_them():
    spec = spec_of(keys_sweep('mode = "continuous"', 'initial = { filter = "steady" }',
                              "clip = true"))
    s = spec.setup
    assert (s.robot, s.robot_options, s.mode, s.filter_init, s.clip, s.duration) == (
        "direct_drive_2dof", {}, "continuous", "steady", True, 0.2)
    (m,) = member_factory(spec).all()
    run = bt.sweep.simulate_member(spec, m)
    # e(0) = q_d(0) - 0 = (5, 10) deg; the steady start r(0) = U e(0) makes xi(0) = 0 (Eq. (13)),
    # where the zero start would give xi(0) = U e(0) = 500 e(0)
    assert np.all(np.abs(m.e0) > 0.08)
    np.testing.assert_allclose(run.xi[0], [0.0, 0.0], atol=1e-9)
    assert run.metadata["clip"] is True


def test_a_urdf_path_in_setup_robot_is_made_absolute(tmp_path):
    urdf = tmp_path / "arms" / "two.urdf"
    urdf.parent.mkdir()
    urdf.write_text(bt.model_path("direct_drive_2dof").read_text())
    text = small(0.2).replace(NEW_ROBOT, 'robot = { path = "arms/two.urdf" }')
    spec = load_sweep(write(tmp_path, text))
    assert spec.setup.robot == str(urdf.resolve())
    with pytest.warns(FutureWarning, match=r"\[setup.robot\] path = 'arms/two.urdf'"):
        old = load_sweep(write(tmp_path, small(0.2).replace(NEW_ROBOT, 'robot = "arms/two.urdf"'),
                               "old.toml"))
    assert old.setup.robot == spec.setup.robot


@pytest.mark.parametrize(
    "line, message",
    [
        ('mdoe = "sampled"', r"unknown key 'mdoe'; did you mean 'mode'\? valid keys: robot,"),
        ('initial = { filtr = "zero" }',
         r"unknown key 'filtr' in \[setup.initial\]; did you mean 'filter'\?"),
        ('initial = { filter = [0.0, 0.0] }', r"\[setup.initial\] filter must be one of zero, "
                                             "steady"),
        ('mode = "fast"', r"unknown simulation mode 'fast'; known: continuous, sampled"),
        ('simulation = "sampled"\nmode = "sampled"', r"give mode only \(the old simulation"),
    ],
)
def test_setup_keys_are_checked_with_the_fix(line, message):
    with pytest.raises(ConfigError, match=message):
        spec_of(small(setup=line))
    with pytest.raises(ConfigError, match=r"^test.toml \[setup\] duration \[s\] must be a "
                                          "positive finite number, got -1.0$"):
        spec_of(small(duration=-1.0))


def test_unknown_setup_robot_key_suggests_the_closest():
    with pytest.raises(ConfigError, match=r"unknown key 'nmae' in \[setup.robot\]; did you mean "
                                          "'name'"):
        spec_of(small().replace(NEW_ROBOT, 'robot = { nmae = "ur5" }'))
    with pytest.raises(ConfigError, match=r"\[setup.robot\] needs exactly one of name"):
        spec_of(small().replace(NEW_ROBOT, "robot = { }"))
    with pytest.raises(ConfigError, match=r"robot is required: \[setup.robot\] name"):
        spec_of(small().replace(NEW_ROBOT, ""))


# -- members -------------------------------------------------------------------------------------


def test_members_grid_order_and_common_random_numbers():
    spec = spec_of(small(grid='payload = [0.0, 0.5]'))
    members = member_factory(spec).all()
    assert spec.size == len(members) == 2 * 2 * 3
    assert [m.index for m in members] == list(range(12))
    # the first grid axis (payload, written first) varies slowest, samples fastest
    assert [a.name for a in spec.grid] == ["payload", "controller"]
    assert [m.payload for m in members[:6]] == [0.0] * 6
    assert [m.controller for m in members[:6]] == ["liu_zhu"] * 3 + ["msc"] * 3
    assert [m.sample for m in members[:6]] == [0, 1, 2] * 2
    by_sample: dict[int, list[np.ndarray]] = {}
    for m in members:
        by_sample.setdefault(m.sample, []).append(m.mass_error)
    for draws in by_sample.values():  # sample s is the same plant at every grid point
        assert all(np.array_equal(d, draws[0]) for d in draws)
    assert not np.array_equal(by_sample[0][0], by_sample[1][0])
    assert all(np.all(np.abs(m.mass_error) <= 0.2) and m.mass_error.shape == (2,) for m in members)
    # adding another random axis does not change this axis's draws
    more = member_factory(spec_of(small(grid='payload = [0.0, 0.5]',
                                        random='noise = { uniform = [0.0, 1e-4] }'))).all()
    assert all(np.array_equal(a.mass_error, b.mass_error) for a, b in zip(members, more))
    assert len({m.noise for m in more}) == 3


def test_ties_scales_and_per_joint_axes():
    spec = spec_of(small(grid="kp_scale = [1.0, 2.0]\n[grid.ke]\njoint1 = [1.5, 4.0]").replace(
        'controller = ["liu_zhu", "msc"]', ""))
    members = member_factory(spec).all()
    assert len(members) == 4 * 3
    for m in members:
        np.testing.assert_array_equal(m.gains["kxi"], m.gains["ke"])  # kxi = "ke"
        assert m.gains["ke"][1] == 2.0  # joint2 keeps [base.liu_zhu]'s value
        assert m.gains["ke"][0] == m.axes["ke.joint1"]
        np.testing.assert_array_equal(m.gains["kp"], np.array([4.5, 4.0]) * m.axes["kp_scale"])
        np.testing.assert_array_equal(m.gains["u"], [500.0, 500.0])
        np.testing.assert_allclose(m.e0, np.deg2rad([5.0, 10.0]))  # q_d(0) - q0, q0 = 0


def test_initial_errors_by_scale_and_by_value():
    spec = spec_of(small(grid="e0_scale = [0.0, 2.0]").replace(
        'controller = ["liu_zhu", "msc"]', ""))
    qd0 = np.deg2rad([5.0, 10.0])  # the paper's q_d(0); q0 = 0 gives e(0) = q_d(0)
    for m in member_factory(spec).all():
        np.testing.assert_allclose(m.e0, m.axes["e0_scale"] * qd0, rtol=1e-15)
        np.testing.assert_allclose(m.q0, qd0 - m.e0, rtol=1e-15)
    spec = spec_of(small(base="e0 = [0.1, -0.2]"))
    m = member_factory(spec).all()[0]
    np.testing.assert_allclose(m.q0, qd0 - [0.1, -0.2], rtol=1e-15)
    run = bt.sweep.simulate_member(spec, m)
    np.testing.assert_allclose(run.e[0], [0.1, -0.2], atol=1e-15)
    with pytest.raises(ConfigError, match="give q0 or e0, not both"):
        spec_of(small(base="e0 = 0.1\nq0 = 0.0"))


# -- perturbed plants and the encoder ------------------------------------------------------------


def test_perturbed_model_identities(arm2, rng):
    q = rng.uniform(-np.pi, np.pi, 2)
    same = perturbed_robot(arm2)
    np.testing.assert_array_equal(mass_matrix(same, q), mass_matrix(arm2, q))
    # scaling every mass and every rotational inertia by 1.2 scales M(q) and G(q) by 1.2
    heavy = perturbed_robot(arm2, 0.2, 0.2, [0.1, -0.5])
    np.testing.assert_allclose(mass_matrix(heavy, q), 1.2 * mass_matrix(arm2, q), rtol=1e-13)
    np.testing.assert_allclose(gravity(heavy, q), 1.2 * gravity(arm2, q), rtol=1e-13)
    np.testing.assert_allclose(heavy.friction, arm2.friction * [1.1, 0.5], rtol=1e-15)
    np.testing.assert_array_equal(heavy.effort_limit, arm2.effort_limit)
    assert arm2.model.inertias[1].mass == 10.0  # the nominal model is untouched
    # a 1 kg point payload at the tool, 0.4 m beyond joint 2 along link 2
    m, l2, l1 = 1.0, 0.4, 0.6006122448979592
    load = perturbed_robot(arm2, payload=m)
    dM = mass_matrix(load, q) - mass_matrix(arm2, q)
    c2 = np.cos(q[1])
    expected = m * np.array(
        [[l1**2 + l2**2 + 2 * l1 * l2 * c2, l2**2 + l1 * l2 * c2], [l2**2 + l1 * l2 * c2, l2**2]]
    )
    np.testing.assert_allclose(dM, expected, atol=1e-12)
    g = 9.81
    dG = gravity(load, q) - gravity(arm2, q)
    s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
    np.testing.assert_allclose(dG, m * g * np.array([l1 * s1 + l2 * s12, l2 * s12]), atol=1e-12)


def test_a_payload_frame_a_fixed_joint_shares_with_its_link(tmp_path, arm2, rng):
    """The Z1's gripperStator names a fixed joint and its child link, so Pinocchio holds two
    frames of that name and its own lookup refused it ("Several frames match"): the payload
    goes on the link's frame, as on the 2-DOF arm's tool when its joint takes the tool's name
    (the same point payload as at "tool": the identity of the test above)."""
    text = (Path(__file__).resolve().parent.parent / "models" / "direct_drive_2dof.urdf"
            ).read_text()
    assert 'joint name="tool_joint"' in text
    path = tmp_path / "same_names.urdf"
    path.write_text(text.replace('joint name="tool_joint"', 'joint name="tool"'))
    robot = bt.load_urdf(path)
    assert sum(f.name == "tool" for f in robot.model.frames) == 2
    q = rng.uniform(-np.pi, np.pi, 2)
    np.testing.assert_allclose(
        mass_matrix(perturbed_robot(robot, payload=1.0, payload_frame="tool"), q),
        mass_matrix(perturbed_robot(arm2, payload=1.0, payload_frame="tool"), q), rtol=1e-14)
    z1 = bt.load_robot("z1")
    assert perturbed_robot(z1, payload=0.2, payload_frame="gripperStator").nv == z1.nv


def test_model_error_in_the_controller_and_payload_in_the_plant(arm2, rng):
    text = small(setup='model_error = "controller"',
                 base="mass_error = 0.2\ninertia_error = 0.2\npayload = 1.0")
    spec = spec_of(text.replace("mass_error = { uniform = [-0.2, 0.2] }", ""))
    ctx = context(spec)
    m = member_factory(spec).all()[0]
    plant, believed = ctx.models(m)
    q = rng.uniform(-np.pi, np.pi, 2)
    np.testing.assert_allclose(mass_matrix(believed, q), 1.2 * mass_matrix(arm2, q), rtol=1e-13)
    np.testing.assert_allclose(mass_matrix(plant, q),
                               mass_matrix(perturbed_robot(arm2, payload=1.0), q), rtol=1e-15)
    assert ctx.controller(m, believed).robot is believed
    # the certificate is that of the model the controller believes
    ok, bound = certificate(ctx, m)
    cert = certify(ctx.controller(m, believed), ctx.trajectory, spec.setup.duration)
    np.testing.assert_allclose(bound, [j.bound for j in cert.joints], rtol=1e-12)


def test_a_spline_from_csv_next_to_the_sweep_file(tmp_path):
    (tmp_path / "way.csv").write_text("t,joint1 [deg],joint2 [deg]\n0,0,0\n1,20,-10\n2,10,5\n")
    path = write(tmp_path, small(setup='trajectory = { type = "spline", csv = "way.csv" }'))
    spec = load_sweep(path)
    assert spec.setup.trajectory["csv"] == str(tmp_path / "way.csv")  # absolute, for workers
    q, _, _ = context(spec).trajectory.evaluate(1.0)
    np.testing.assert_allclose(q, np.deg2rad([20.0, -10.0]), atol=1e-12)


def test_a_trajectory_outside_the_limits_is_refused():
    traj = ('trajectory = { type = "ramped_sinusoid", offset = [7.0, 0.0], amplitude = 0.1, '
            "omega = 1.0 }")
    with pytest.raises(ConfigError, match="trajectory: joint 'joint1' leaves its position limits"):
        context(spec_of(small(setup=traj)))


def test_encoder_quantizes_and_its_noise_is_reproducible(rng):
    q = rng.uniform(-3, 3, 1000)
    enc = Encoder(4096)
    step = 2 * np.pi / 4096
    y = enc(q)
    np.testing.assert_allclose(np.round(y / step), y / step, atol=1e-9)
    assert np.max(np.abs(y - q)) <= step / 2 + 1e-15
    noisy = Encoder(0, 1e-3, (1, 2, 3))
    a = noisy(q)
    noisy.reset()
    np.testing.assert_array_equal(noisy(q), a)
    assert 0.8e-3 < np.std(a - q) < 1.2e-3
    assert Encoder().exact and not enc.exact


def test_an_encoder_reads_angles_and_leaves_a_prismatic_joint_exact(rng):
    """Counts per revolution and a noise in rad are angles: on a SCARA (two revolute joints, a
    prismatic quill in m) the quill is read exactly, the angles quantized and noisy as alone;
    a batch of such encoders reads, row by row, what each reads alone (to the bit)."""
    from boundtrack.sim.measure import Readings

    angles = np.array([True, True, False])
    q = np.column_stack([rng.uniform(-3, 3, (50, 2)), rng.uniform(0.0, 0.2, 50)])
    step = 2 * np.pi / 4096
    coarse = Encoder(4096, angles=angles)
    y = np.array([coarse(row) for row in q])
    np.testing.assert_array_equal(y[:, 2], q[:, 2])
    np.testing.assert_allclose(np.round(y[:, :2] / step), y[:, :2] / step, atol=1e-9)
    noisy = Encoder(4096, 1e-3, (7,), angles=angles)
    alone = [noisy(row) for row in q[:3]]
    assert all(a[2] == row[2] for a, row in zip(alone, q[:3]))
    noisy.reset()
    batch = Readings([Encoder(4096, angles=angles), noisy, None])
    for k in range(3):
        rows = batch(q[k:k + 1].repeat(3, axis=0))
        np.testing.assert_array_equal(rows[0], coarse(q[k]))
        np.testing.assert_array_equal(rows[1], alone[k])
        np.testing.assert_array_equal(rows[2], q[k])
    assert Encoder(4096, angles=np.ones(3, dtype=bool)).angles is None  # every joint: as before


def test_plant_loop_equals_simulate_sampled_for_the_nominal_plant(arm2):
    ctrl = bt.make_controller("liu_zhu", arm2, paper.paper_gains(arm2, "liu_zhu"))
    ref = simulate_sampled(ctrl, bt.paper_trajectory(), 1.0, q0=[0.0, 0.0])
    run = simulate_sampled(ctrl, bt.paper_trajectory(), 1.0, q0=[0.0, 0.0], plant=arm2,
                           measure=Encoder())
    for key in ("t", "q", "v", "q_des", "qd_des", "e", "xi", "tau"):
        np.testing.assert_array_equal(getattr(run, key), getattr(ref, key), err_msg=key)


def test_plant_loop_uses_the_plant_and_scores_the_true_error(arm2):
    ctrl = bt.make_controller("liu_zhu", arm2, paper.paper_gains(arm2, "liu_zhu"))
    traj = bt.paper_trajectory()
    nominal = simulate_sampled(ctrl, traj, 1.0, plant=arm2)
    heavy = simulate_sampled(ctrl, traj, 1.0, plant=perturbed_robot(arm2, 0.2))
    assert not np.allclose(heavy.q, nominal.q)
    coarse = simulate_sampled(ctrl, traj, 1.0, plant=arm2, measure=Encoder(256))
    np.testing.assert_array_equal(coarse.e, coarse.q_des - coarse.q)  # true, not measured, error
    assert not np.allclose(coarse.tau, nominal.tau)


# -- scores --------------------------------------------------------------------------------------


def test_member_certificate_agrees_with_certify():
    spec = spec_of(small(10.0, grid="[grid.kp]\njoint1 = [4.5, 12.0, 14.0]").replace(
        '"msc"]', '"msc", "loria_ortega"]'))
    ctx = context(spec)
    seen = set()
    for m in member_factory(spec).all():
        if m.sample:
            continue
        ok, bound = certificate(ctx, m)
        cert = certify(ctx.controller(m, ctx.robot), ctx.trajectory, spec.setup.duration)
        assert ok == cert.certified
        np.testing.assert_allclose(bound, [j.bound for j in cert.joints], rtol=1e-12)
        seen.add((m.controller, m.gains["kp"][0], ok))
    assert ("liu_zhu", 4.5, True) in seen and ("liu_zhu", 14.0, False) in seen
    assert ("loria_ortega", 4.5, False) in seen  # unsaturated: no bound


def test_row_holds_every_input_and_score():
    spec = spec_of(small(duration=0.5))
    ctx = context(spec)
    m = member_factory(spec).all()[0]
    row = evaluate_member(spec, m)
    for col in ("member", "controller", "kp.joint1", "kxi.joint2", "u.joint1", "e0.joint2",
                "q0.joint1", "mass_error.link1", "inertia_error.link2", "friction_error.joint1",
                "payload", "encoder_counts", "noise", "rate", "ok", "rms.joint1", "rms_norm",
                "adjust.joint2", "overshoot.joint1", "peak_tau.joint2", "peak_ratio", "limit_hit",
                "limit_joints", "limit_time", "certified", "bound.joint1"):
        assert col in row, col
    run = bt.sweep.simulate_member(spec, m)
    assert row["rms_norm"] == bt.metrics.rms_norm(run)
    assert row["peak_tau.joint1"] == np.max(np.abs(run.tau[:, 0]))
    peaks = np.max(np.abs(run.tau), axis=0)
    assert row["peak_ratio"] == pytest.approx(np.max(peaks / ctx.robot.effort_limit))
    assert row["ok"] is True and row["certified"] is True and row["limit_hit"] is False


def _same_row(a: dict, b: dict) -> bool:
    """Equal rows, floats bit for bit (NaN equal to NaN): the batched simulator's contract."""
    return a.keys() == b.keys() and all(
        (a[k] == b[k] or (np.isnan(a[k]) and np.isnan(b[k])))
        if isinstance(a[k], float) else a[k] == b[k]
        for k in a
    )


def test_batched_rows_equal_the_per_member_rows():
    # two saturations (atan, linear), perturbed plants and friction, a payload, encoder
    # members (quantization and noise, batched too) and, at 20 Hz, members that diverge
    text = small(duration=2.0, grid="rate = [1000.0, 20.0]", base="payload = 0.3").replace(
        '"msc"]', '"msc", "loria_ortega"]').replace("samples = 3", "samples = 4").replace(
        "encoder_counts = { choice = [4096, 65536] }",
        "encoder_counts = { choice = [0, 65536] }\nfriction_error = { uniform = [-0.2, 0.2] }"
        "\nnoise = { choice = [0.0, 1e-4] }")
    assert all(batchable(spec_of(text), m) for m in member_factory(spec_of(text)).all())
    spec = spec_of(text)
    members = member_factory(spec).all()
    batched = bt.sweep.evaluate_batch(spec, members)
    alone = [evaluate_member(spec, m) for m in members]
    assert all(_same_row(a, b) for a, b in zip(batched, alone))
    assert any(not r["ok"] for r in alone) and any(r["ok"] for r in alone)
    assert {m.encoder_counts for m in members} == {0, 65536}


def test_a_diverging_member_is_a_failed_row_not_a_crash():
    spec = spec_of(small(duration=2.0, base="rate = 20.0").replace(
        'controller = ["liu_zhu", "msc"]', 'controller = ["loria_ortega"]'))
    row = evaluate_member(spec, member_factory(spec).all()[0])
    assert row["ok"] is False and "diverged" in str(row["message"])
    assert np.isnan(row["rms_norm"]) and row["limit_hit"] is True


def test_a_sweep_whose_every_member_diverged_draws_no_empty_figure(tmp_path, capsys):
    """Every member diverges: no box plot or heatmap without a box or a cell (it used to
    draw empty axes, then to fail), summary.md and the command say why."""
    from boundtrack.cli.main import main

    text = small(duration=2.0, base="rate = 20.0", grid="[grid.kp]\njoint1 = [4.5, 6.0]")
    path = write(tmp_path, text.replace('controller = ["liu_zhu", "msc"]',
                                        'controller = ["loria_ortega"]').replace(
        "samples = 3", "samples = 2"))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "0",
                 "--no-progress"]) == 0
    out, err = capsys.readouterr()
    assert not list((tmp_path / "out").glob("*.png"))
    assert "results.parquet, summary.md" in out
    assert "warning: every member failed, so no figure was drawn (most often: the run " \
           "diverged at t = " in err
    summary = (tmp_path / "out" / "summary.md").read_text(encoding="utf-8")
    assert "No member ran to the end, so no figure was drawn" in summary


# -- runs, resume, report ------------------------------------------------------------------------


def test_run_report_and_a_second_run_reuses_everything(tmp_path):
    text = small(duration=0.5, grid="[grid.kp]\njoint1 = [4.5, 6.0]\njoint2 = [2.0, 20.0]")
    spec = spec_of(text)
    res = run_sweep(spec, tmp_path / "out", workers=0, progress=False)
    t = res.table
    assert t["member"].tolist() == list(range(spec.size)) and res.computed == spec.size
    on_disk = pd.read_parquet(tmp_path / "out" / "results.parquet")
    pd.testing.assert_frame_equal(on_disk, t, check_exact=True)
    names = {f.name for f in res.files}
    assert {"results.parquet", "summary.md", "heatmap_rms.png", "dist_rms.png",
            "dist_peak_torque.png"} <= names
    summary = (tmp_path / "out" / "summary.md").read_text()
    for head in ("## Best certified settings", "## Torque limits without saturation",
                 "## Sensitivity to each perturbation"):
        assert head in summary
    best = summary.split("## Best certified settings")[1].split("not certified")[0]
    rows = [r.split(" | ") for r in best.splitlines() if r.startswith(("| liu", "| msc"))]
    assert len(rows) == 4  # (kp1, kp2) = (4.5 | 6, 2) for both controllers: 4 of 8 certified
    assert all(r[2] == "2" and r[3] == "yes" for r in rows)  # kp2 = 20 breaks Eq. (16)
    assert not t.loc[t["kp.joint2"] == 20.0, "certified"].any()
    sens = summary.split("## Sensitivity to each perturbation")[1]
    assert "| `mass_error.link1` | liu_zhu |" in sens and "| thirds |" in sens
    assert "`encoder_counts`" not in sens  # its three draws happen to pick 4096 each time
    again = run_sweep(spec, tmp_path / "out", workers=0, progress=False)
    assert again.computed == 0 and again.reused == spec.size
    pd.testing.assert_frame_equal(again.table, t, check_exact=True)
    text = repr(again)  # one line, not the spec and the table
    assert "\n" not in text and len(text) < 300
    assert f"{spec.size} members, 0 computed, {spec.size} reused" in text


def test_a_grid_of_per_joint_initial_errors_is_reported(tmp_path):
    """[grid] e0 of per-joint lists is a text column of the table (one value per grid point);
    the report leaves it out of the numeric inputs it plots instead of failing on its dtype."""
    spec = spec_of(small(duration=0.1, grid="e0 = [[0.1, 0.2], [0.2, 0.1]]"))
    res = run_sweep(spec, tmp_path / "out", workers=0, progress=False)
    assert set(res.table["e0"]) == {"[0.1, 0.2]", "[0.2, 0.1]"}
    assert {"summary.md", "results.parquet"} <= {f.name for f in res.files}
    assert "e0.joint2" in res.table.columns  # each joint's value as a number

def test_batches_are_fixed_blocks_of_members_whatever_is_done():
    from boundtrack.sweep.runner import batches_of

    members = member_factory(spec_of(small())).all()  # 6 members
    assert [[m.index for m in b] for b in batches_of(members, 4)] == [[0, 1, 2, 3], [4, 5]]
    # with members 0, 1 and 4 done, the rest keep their blocks: never [2, 3, 5]
    left = batches_of(members, 4, {0, 1, 4})
    assert [[m.index for m in b] for b in left] == [[2, 3], [5]]


def test_a_folder_of_another_sweep_or_a_live_lock_is_refused(tmp_path):
    spec = spec_of(small(duration=0.2))
    run_sweep(spec, tmp_path / "out", workers=0, progress=False, report=False)
    other = spec_of(small(duration=0.3))
    with pytest.raises(ConfigError, match="the sweep file test.toml changed since the parts in"):
        run_sweep(other, tmp_path / "out", workers=0, progress=False)
    renamed = spec_of(small(duration=0.2).replace('"small"', '"big"'))
    with pytest.raises(ConfigError, match="holds the results of another sweep .'small', 6 memb"):
        run_sweep(renamed, tmp_path / "out", workers=0, progress=False)
    hold = (
        "import fcntl, os, sys, time\n"
        "fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
        "fcntl.flock(fd, fcntl.LOCK_EX); os.write(fd, str(os.getpid()).encode())\n"
        "print('holding', flush=True); time.sleep(30)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", hold, str(tmp_path / "out" / ".lock")],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "holding"  # type: ignore[union-attr]
        with pytest.raises(ConfigError, match=f"process {holder.pid} holds its lock"):
            run_sweep(spec, tmp_path / "out", workers=0, progress=False)
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: the kernel released its lock
    run_sweep(spec, tmp_path / "out", workers=0, progress=False, report=False)
    assert (tmp_path / "out" / ".lock").read_text() == ""  # left in place, held by no one


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(*args: str, **kw) -> subprocess.Popen:  # type: ignore[no-untyped-def]
    """The command line in a child process whose Ctrl-C is Python's, whatever this process
    inherited: a shell without job control starts background jobs with SIGINT ignored, which a
    child would inherit (and Python then leaves SIGINT ignored)."""
    return subprocess.Popen([sys.executable, "-m", "boundtrack.cli.main", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint, **kw)


def _descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _gone(procs: list[psutil.Process], timeout: float = 15.0) -> list[psutil.Process]:
    """Those of ``procs`` still running after ``timeout`` [s]."""
    _, alive = psutil.wait_procs(procs, timeout=timeout)
    return [p for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]


# SIGTERM takes the path of SIGINT (Ctrl-C, in the default run): in the slow step
@pytest.mark.parametrize("sig", [signal.SIGINT,
                                 pytest.param(signal.SIGTERM, marks=pytest.mark.slow),
                                 signal.SIGKILL],
                         ids=["SIGINT", "SIGTERM", "SIGKILL"])
def test_interrupted_sweep_resumes_to_the_uninterrupted_table(tmp_path, sig):
    text = small(duration=1.0).replace("samples = 3", "samples = 6").replace(
        "batch_size = 2", "batch_size = 1").replace('"msc"]', '"msc", "loria_ortega"]')
    path = write(tmp_path, text)
    spec = load_sweep(path)
    out = tmp_path / "out"
    proc = _cli("sweep", str(path), "--out", str(out), "--workers", "2", "--no-progress")
    children: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "parts").glob("part-*.parquet"))) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no batch finished within 120 s"
            children = _descendants(proc.pid) or children
            time.sleep(0.01)
        children = _descendants(proc.pid) or children
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert len(children) >= 2  # the two workers (and multiprocessing's helper)
    assert not _gone(children), "worker processes outlived the interrupted sweep"
    done = SweepStore(out, spec.fingerprint(), spec.name, spec.size).done()
    assert 2 <= len(done) < spec.size, "the sweep was not interrupted midway"
    if sig != signal.SIGKILL:  # Ctrl-C, and SIGTERM alike: stopped cleanly
        assert proc.returncode == 130
        assert f"of {spec.size} members saved" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    resumed = run_sweep(spec, out, workers=0, progress=False, report=False)
    assert (resumed.computed, resumed.reused) == (spec.size - len(done), len(done))
    table = pd.read_parquet(out / "results.parquet")
    assert table["member"].tolist() == list(range(spec.size))  # none lost, none twice
    reference = run_sweep(spec, tmp_path / "ref", workers=0, progress=False, report=False)
    pd.testing.assert_frame_equal(table, reference.table, check_exact=True)


def test_a_worker_killed_from_outside_stops_the_sweep_instead_of_hanging(tmp_path):
    text = small(duration=1.0).replace("samples = 3", "samples = 6").replace(
        "batch_size = 2", "batch_size = 1")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    proc = _cli("sweep", str(path), "--out", str(out), "--workers", "2", "--no-progress")
    try:
        deadline = time.monotonic() + 120
        while not list((out / "parts").glob("part-*.parquet")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        children = _descendants(proc.pid)
        workers = [c for c in children if "spawn_main" in " ".join(c.cmdline())]
        assert workers
        workers[0].kill()
        _, err = proc.communicate(timeout=60)  # no hang
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 3 and "a worker process died" in err and "Traceback" not in err
    assert not _gone(children)
    spec = load_sweep(path)
    resumed = run_sweep(spec, out, workers=0, progress=False, report=False)
    assert resumed.reused >= 1 and len(resumed.table) == spec.size


def test_dask_cluster_gives_the_local_table_and_leaves_no_process(tmp_path):
    dask = Path(sys.executable).with_name("dask")
    assert dask.exists(), f"the dask command line ({dask}) comes with the sweep extra"
    sched_file = tmp_path / "scheduler.json"
    logs = tmp_path / "logs"
    logs.mkdir()
    started: list[subprocess.Popen] = []
    tree: list[psutil.Process] = []

    def start(name: str, *args: str) -> subprocess.Popen:
        with open(logs / f"{name}.log", "w") as log:
            p = subprocess.Popen([str(dask), *args], stdout=log, stderr=subprocess.STDOUT,
                                 start_new_session=True, cwd=tmp_path)
        started.append(p)
        return p

    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
              "--scheduler-file", str(sched_file))
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline, (logs / "scheduler.log").read_text()
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in (1, 2):
            start(f"worker{i}", "worker", "--scheduler-file", str(sched_file), "--host",
                  "127.0.0.1", "--nthreads", "1", "--no-dashboard", "--name", f"w{i}")
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
            assert len(client.scheduler_info()["workers"]) == 2
        path = write(tmp_path, small(duration=0.5))
        run = _cli("sweep", str(path), "--out", str(tmp_path / "dask"), "--scheduler", address,
                   "--no-progress")
        stdout, err = run.communicate(timeout=300)
        assert run.returncode == 0, err
        for p in started:
            tree += [psutil.Process(p.pid)] + _descendants(p.pid)
        remote = pd.read_parquet(tmp_path / "dask" / "results.parquet")
        local = run_sweep(load_sweep(path), tmp_path / "local", workers=0, progress=False,
                          report=False)
        pd.testing.assert_frame_equal(remote, local.table, check_exact=True)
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
    assert len(tree) >= 3
    assert not _gone(tree), "a Dask process outlived the test"


def test_no_scheduler_at_the_address_is_bad_input(tmp_path, monkeypatch):
    from boundtrack.sweep import runner

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT", 1.0)
    with pytest.raises(InputError, match="no Dask scheduler answered within 1 s.*dask scheduler"):
        run_sweep(spec_of(small(0.2)), tmp_path / "o", scheduler="tcp://127.0.0.1:9",
                  progress=False)


def test_cli_reports_a_bad_sweep_file_in_one_line(tmp_path):
    path = write(tmp_path, small(setup="durtion = 2"))
    proc = _cli("sweep", str(path), "--out", str(tmp_path / "o"))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "unknown key 'durtion'" in lines[0] and "Traceback" not in err
    proc = _cli("sweep", str(path).replace("sweep.toml", "missing.toml"))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "no such sweep file" in err


# -- the examples --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["sweep_error_gains", "sweep_robust_2dof", "sweep_robust_ur5"])
def test_examples_parse_and_build_their_members(name):
    spec = load_sweep(ROOT / "examples" / f"{name}.toml")
    members = member_factory(spec).all()
    assert len(members) == spec.size > 1


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sweep_error_gains", "sweep_robust_2dof", "sweep_robust_ur5"])
def test_examples_run(tmp_path, name):
    spec = load_sweep(ROOT / "examples" / f"{name}.toml")
    res = run_sweep(spec, tmp_path / name, progress=False)
    t = res.table
    assert len(t) == spec.size and t["ok"].all()
    assert (tmp_path / name / "summary.md").is_file()
    bounded = t[t["controller"] != "loria_ortega"]
    # certified members never exceed their certified bound, whatever the plant does
    for j in context(spec).joints:
        cert = bounded[bounded["certified"]]
        assert np.all(cert[f"peak_tau.{j}"] <= cert[f"bound.{j}"])


SCARA = Path(__file__).resolve().parent / "data" / "scara.urdf"


def _scara_sweep(base: str = "") -> object:
    """A one-member sweep of scara.urdf (quill stroke [0, 0.2] m, q_d(0) = 0.1 m), ``base`` added
    to its [base] table."""
    return parse_sweep(tomllib.loads(textwrap.dedent(f"""
        [sweep]
        name = "scara"
        [setup]
        robot = {{ path = "{SCARA}" }}
        duration = 0.1
        [setup.trajectory]
        type = "ramped_sinusoid"
        offset = [0.0, 0.0, 0.1]
        amplitude = 0.01
        omega = 1.0
        [base]
        kp = [4.0, 2.0, 10.0]
        kd = [1.0, 0.5, 2.0]
        """) + base), path="t.toml")


def test_a_prismatic_joint_settles_into_its_own_band_of_a_tenth_of_a_millimetre():
    """[setup] band is an angle [rad]; scara.urdf's quill is prismatic and keeps 0.1 mm."""
    from boundtrack.sweep.evaluate import score
    from boundtrack.sweep.report import _md_setting

    spec = _scara_sweep()
    ctx = context(spec)
    m = member_factory(spec).all()[0]
    t = np.linspace(0.0, 0.1, 11)
    e = np.full((t.size, 3), 2e-4)  # 2e-4 rad is inside 0.02 deg, 0.2 mm is outside 0.1 mm
    z = np.zeros_like(e)
    run = bt.Run(t=t, q=z, v=z, q_des=e, qd_des=z, e=e, xi=z, tau=z,
                 metadata={"joint_units": ["rad", "rad", "m"]})
    row = score(ctx, m, run)
    assert row["adjust.j1"] == row["adjust.j2"] == 0.0
    assert np.isnan(row["adjust.quill"])
    result = bt.sweep.SweepResult(spec=spec, out=Path("."), table=pd.DataFrame([row]),
                                  effort_limit=ctx.robot.effort_limit)
    assert "adjusting band 0.02 deg, 0.1 mm on quill." in "\n".join(_md_setting(result))




def test_an_initial_error_that_starts_a_joint_outside_its_limits_is_refused():
    """e0 = 0.5 m would start the quill at -0.4 m: the member, the joint, its limits and the
    key to change are named."""
    with pytest.raises(ConfigError) as exc:
        member_factory(_scara_sweep("e0 = [0.1, 0.1, 0.5]")).all()
    msg = str(exc.value)
    assert msg.startswith("t.toml: member 0: q(0) = q_d(0) - e0 of joint 'quill' is -0.4 m")
    assert "outside its limits [0, 0.2] m" in msg and "smaller e0" in msg
    (m,) = member_factory(_scara_sweep("e0 = [0.1, 0.1, 0.1]")).all()  # q(0) = 0 m: inside
    np.testing.assert_allclose(m.q0, [-0.1, -0.1, 0.0], atol=1e-15)


def test_a_sweep_member_of_a_law_eq15_does_not_bound_is_never_certified(arm2) -> None:
    """member_bound follows certify: a law of one's own is not certified by Eq. (15) unless its
    class says Eq. (15) bounds it."""
    import boundtrack as bt
    from boundtrack.sweep.certificate import member_bound

    class Loud(bt.TrackingController):
        def torque(self, q, e, xi, qd_dot, qd_ddot):  # noqa: ANN001, ANN201
            return 1e6 * np.ones(self.robot.nv)

    gains = bt.Gains.for_robot(arm2, kp=1.0, kd=1.0)
    ff = np.array([1.0, 1.0])
    ok, bound = member_bound(ff, Loud(arm2, gains, "atan"), arm2.effort_limit)
    assert not ok and np.all(np.isinf(bound))
    Loud.bounded_by_eq15 = True  # its author vouches for Eq. (15): bounded as Eq. (14) is
    ok, bound = member_bound(ff, Loud(arm2, gains, "atan"), arm2.effort_limit)
    np.testing.assert_allclose(bound, ff + 2.0 * np.pi / 2)


def _two_draws(name: str, grid: str = ""):  # noqa: ANN202
    """A sweep of the paper's arm over 0.05 s: two random payloads (and ``grid``'s table)."""
    return parse_sweep(tomllib.loads(textwrap.dedent(f"""
        [sweep]
        name = "{name}"
        samples = 2
        seed = 1
        [setup]
        robot = {{ name = "direct_drive_2dof" }}
        duration = 0.05
        [base]
        kp = [4.5, 4.0]
        kd = [1.5, 0.5]
        ke = [3.0, 2.0]
        kxi = "ke"
        [random]
        payload = {{ uniform = [0.0, 0.5] }}
        """) + grid), path="t.toml")


def test_a_third_of_an_input_without_members_reads_as_a_dash_not_nan(tmp_path):
    """Two random draws fill two of the three thirds of x: the third is '—' in summary.md."""
    spec = _two_draws("two_draws")
    result = run_sweep(spec, tmp_path / "out", workers=0, progress=False)
    text = (result.out / "summary.md").read_text(encoding="utf-8")
    row = next(line for line in text.splitlines() if line.startswith("| `payload`"))
    assert "nan" not in text
    assert row.split(" | ")[-2].count("—") == 1 and "thirds" in row


def test_more_worker_processes_than_four_per_core_need_a_confirmation():
    from boundtrack.errors import InputError
    from boundtrack.sweep.budget import check_workers

    check_workers(8, 100, 2, yes=False)  # 4 per core: fine
    check_workers(200, 6, 2, yes=False)  # only 6 batches: 6 processes start
    check_workers(200, 100, 2, yes=True)  # confirmed
    with pytest.raises(InputError, match="would start 9 worker processes on 2 cores.*at most 8"):
        check_workers(9, 100, 2, yes=False)


def test_whole_input_values_are_written_in_full_in_the_summary(tmp_path):
    """4096 counts/rev read '4.1e+03' in the sensitivity table: a value no grid held."""
    spec = _two_draws("encoders", "[grid]\nencoder_counts = [4096, 65536]")
    result = run_sweep(spec, tmp_path / "out", workers=0, progress=False)
    text = (result.out / "summary.md").read_text(encoding="utf-8")
    row = next(line for line in text.splitlines() if line.startswith("| `encoder_counts`"))
    assert "| 4096 … 65536 |" in row and "per value (4096, 65536)" in row


def test_run_sweep_takes_a_path_and_says_what_else_it_takes(tmp_path):
    """From Python, the path of a sweep file runs as its loaded spec does (the same table);
    anything else, or a --workers that is not a whole number, is refused in words."""
    path = write(tmp_path, small(duration=0.2))
    by_path = run_sweep(path, tmp_path / "a", workers=0, progress=False, report=False)
    by_spec = run_sweep(load_sweep(path), tmp_path / "b", workers=0, progress=False,
                        report=False)
    a = pd.read_parquet(tmp_path / "a" / "results.parquet")
    b = pd.read_parquet(tmp_path / "b" / "results.parquet")
    assert by_path.computed == by_spec.computed > 0
    pd.testing.assert_frame_equal(a, b)
    with pytest.raises(bt.InputError, match=r"run_sweep takes a sweep .* got int 42"):
        run_sweep(42, tmp_path / "c")
    with pytest.raises(bt.InputError, match=r"--workers must be a whole number >= 0 .* got '2'"):
        run_sweep(path, tmp_path / "c", workers="2")
    assert not (tmp_path / "c").exists()


def test_the_default_trajectory_on_another_arm_says_to_give_the_arms_own():
    """[setup] without a trajectory takes the paper's, for its 2-DOF arm; on the UR5 (6
    joints) the message says so and how to give one, beside the joint count."""
    text = small(duration=0.2).replace('robot = { name = "direct_drive_2dof" }',
                                       'robot = { name = "ur5" }')
    text = text.replace("kp = [4.5, 4.0]", "kp = 10.0").replace("kd = [1.5, 0.5]", "kd = 2.0")
    text = text.replace("ke = [3.0, 2.0]", "ke = 2.0")
    with pytest.raises(ConfigError) as info:
        context(spec_of(text))
    msg = str(info.value)
    assert "the trajectory has 2 joints, robot ur5 has 6" in msg
    assert ("the paper's trajectory (the default when [setup] names none) is for its 2-DOF "
            "arm: give ur5's own") in msg and "with 6 offsets" in msg
