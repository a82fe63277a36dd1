"""Batched sampled-data simulation: every member equals the same loop run alone."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.model.load import robot_from_model
from boundtrack.sim.batch import BatchMember, simulate_batch, with_friction
from boundtrack.sim.sampled import simulate_sampled

KEYS = ("q", "v", "e", "xi", "tau", "q_des", "qd_des")


@pytest.fixture(autouse=True)
def numpy_tick(monkeypatch: pytest.MonkeyPatch) -> None:
    """Single runs on the numpy tick, whose operations the batch repeats bit for bit (the
    optional compiled tick agrees to rounding: see test_compiled_single_runs_agree_to_1e9)."""
    monkeypatch.setenv("BOUNDTRACK_NUMBA", "0")


def assert_same_run(a: bt.Run, b: bt.Run, exact: bool = True) -> None:
    assert a.t.shape == b.t.shape
    np.testing.assert_array_equal(a.t, b.t)
    for k in KEYS:
        x, y = getattr(a, k), getattr(b, k)
        if exact:
            np.testing.assert_array_equal(x, y, err_msg=k)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-9, err_msg=k)
    assert a.success == b.success and a.message == b.message


@pytest.fixture(scope="module")
def ctrl(arm2: bt.Robot, paper_gains: bt.Gains) -> bt.TrackingController:
    return bt.make_controller("liu_zhu", arm2, paper_gains)


def gain_set(robot: bt.Robot, i: int) -> bt.Gains:
    return bt.Gains.for_robot(robot, kp=[4.5 * (1 + 0.3 * i), 4.0], kd=[1.5, 0.5 + 0.1 * i],
                              ke=[3.0, 2.0 + 0.5 * i], kxi=[3.0, 2.0], u=[500.0, 300.0 + 50 * i])


def test_members_with_their_own_gains_initial_states_and_filter_starts(arm2, ctrl) -> None:
    rng = np.random.default_rng(7)
    inits = ["zero", "steady", np.array([0.5, -0.3])]
    members = [
        BatchMember(gains=gain_set(arm2, i), q0=rng.normal(size=2) * 0.3,
                    v0=rng.normal(size=2) * 0.1, filter_init=inits[i % 3])
        for i in range(5)
    ]
    tr = bt.paper_trajectory()
    batch = simulate_batch(ctrl, tr, 0.4, members, num_threads=1)
    assert batch.size == 5 and batch.success.all() and batch.member_steps == 5 * 400
    for i, m in enumerate(members):
        c = bt.make_controller("liu_zhu", arm2, m.gains)
        single = simulate_sampled(c, tr, 0.4, q0=m.q0, v0=m.v0, filter_init=m.filter_init)
        member = batch.run(i)
        assert_same_run(member, single)  # bit for bit
        assert member.metadata["controller"]["gains"] == m.gains.to_dict()
        np.testing.assert_allclose(batch.rms[i], bt.metrics.rms(single), rtol=1e-12)
        np.testing.assert_array_equal(batch.peak_torque[i], np.max(np.abs(single.tau), axis=0))
        np.testing.assert_array_equal(batch.q_final[i], single.q[-1])


@pytest.mark.parametrize("name,sat", [("msc", "atan"), ("loria_nijmeijer", "tanh"),
                                      ("loria_ortega", "linear")])
def test_every_saturation_clipping_and_substeps(arm2, name, sat) -> None:
    g = bt.Gains.for_robot(arm2, kp=[40.0, 15.0], kd=[8.0, 4.0], u=400.0)
    c = bt.make_controller(name, arm2, g)
    assert c.saturation.name == sat
    tr = bt.paper_trajectory()
    members = [BatchMember(q0=[0.4, -0.6]), BatchMember(q0=[-0.2, 0.3])]
    batch = simulate_batch(c, tr, 0.3, members, rate=500.0, substeps=2, clip=True,
                           num_threads=1)
    for i, m in enumerate(members):
        single = simulate_sampled(c, tr, 0.3, rate=500.0, substeps=2, clip=True, q0=m.q0)
        assert_same_run(batch.run(i), single)
        assert np.all(np.abs(single.tau) <= arm2.effort_limit)


def perturbed(robot: bt.Robot, mass_scale: float, friction: list[float]) -> bt.Robot:
    model = pin.Model(robot.model)
    for j in range(1, model.njoints):
        I = model.inertias[j]
        model.inertias[j] = pin.Inertia(I.mass * mass_scale, I.lever.copy(),
                                        I.inertia * mass_scale)
    return robot_from_model(model, name=f"{robot.name}_x{mass_scale}", source="test",
                            friction=friction)


def test_perturbed_plants_and_believed_models(arm2, ctrl) -> None:
    heavy = perturbed(arm2, 1.2, [3.0, 0.3])
    light = perturbed(arm2, 0.8, [2.0, 0.1])
    members = [
        BatchMember(plant=heavy, q0=[0.1, 0.2]),                 # plant differs
        BatchMember(model=light, q0=[0.1, 0.2]),                 # the controller believes light
        BatchMember(q0=[0.1, 0.2]),                              # nominal
        BatchMember(plant=light, model=heavy, q0=[-0.1, 0.3]),   # both differ
        BatchMember(plant=heavy, q0=[0.3, 0.0]),                 # same plant as member 0
    ]
    tr = bt.paper_trajectory()
    batch = simulate_batch(ctrl, tr, 0.3, members, num_threads=2)
    # members sharing a Pinocchio model share one batched call
    assert batch.metadata["batch"]["plant_calls_per_stage"] == 3
    for i, m in enumerate(members):
        plant = m.plant or arm2
        believed = m.model or arm2
        c = bt.make_controller("liu_zhu", believed, ctrl.gains)
        member = batch.run(i)
        assert_same_run(member, simulate_sampled(c, tr, 0.3, q0=m.q0, plant=plant))
        assert member.metadata["plant_friction"] == plant.friction.tolist()
        assert member.metadata["friction"] == believed.friction.tolist()


def test_friction_copies_share_one_batched_call(arm2, ctrl) -> None:
    plants = [with_friction(arm2, [2.5 * s, 0.2 * s]) for s in (0.5, 1.0, 2.0)]
    assert all(p.model is arm2.model for p in plants)
    members = [BatchMember(plant=p, q0=[0.2, 0.1]) for p in plants]
    tr = bt.paper_trajectory()
    batch = simulate_batch(ctrl, tr, 0.3, members, num_threads=1)
    assert batch.metadata["batch"]["plant_calls_per_stage"] == 1
    for i, p in enumerate(plants):
        assert_same_run(batch.run(i), simulate_sampled(ctrl, tr, 0.3, q0=[0.2, 0.1], plant=p))
    assert not np.array_equal(batch.q_final[0], batch.q_final[2])
    with pytest.raises(bt.InputError, match="friction"):
        with_friction(arm2, [-1.0, 0.0])


def test_a_diverging_member_stops_alone_with_the_single_runs_partial_run(arm2) -> None:
    g_bad = bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[400.0, 400.0], u=500)
    g_ok = bt.Gains.for_robot(arm2, kp=[4.5, 4.0], kd=[1.5, 0.5], u=500)
    c = bt.make_controller("loria_ortega", arm2, g_ok)
    tr = bt.paper_trajectory()
    members = [BatchMember(q0=[0.5, 0.5]), BatchMember(gains=g_bad, q0=[0.5, 0.5])]
    batch = simulate_batch(c, tr, 3.0, members, rate=100.0, num_threads=1)
    assert batch.success.tolist() == [True, False]
    with pytest.raises(bt.SimulationError) as info:
        simulate_sampled(bt.make_controller("loria_ortega", arm2, g_bad), tr, 3.0, rate=100.0,
                         q0=[0.5, 0.5])
    assert_same_run(batch.run(1), info.value.run)
    assert batch.messages[1] == str(info.value.run.message) and batch.messages[0] == ""
    assert batch.samples[1] == info.value.run.t.size < batch.samples[0] == 301
    assert np.all(np.isnan(batch.q[1, batch.samples[1]:]))
    assert_same_run(batch.run(0), simulate_sampled(c, tr, 3.0, rate=100.0, q0=[0.5, 0.5]))


def test_continuous_joints_agree_to_1e9() -> None:
    robot = bt.load_robot("kinova")
    assert robot.has_continuous
    g = bt.Gains.for_robot(robot, kp=5.0, kd=2.0, ke=2.0, kxi=1.0, u=100.0)
    c = bt.make_controller("liu_zhu", robot, g)
    q0 = robot.default_posture()
    tr = bt.RampedSinusoid(offset=q0, ramp=0.0, amplitude=0.3, omega=2.0, rate=1.0)
    start = q0.copy()
    start[np.flatnonzero(robot.continuous)[0]] += 2 * np.pi - 0.1  # one turn away, wrapped
    members = [BatchMember(q0=q0 - 0.05), BatchMember(q0=start)]
    batch = simulate_batch(c, tr, 0.2, members, num_threads=1)
    for i, m in enumerate(members):
        assert_same_run(batch.run(i), simulate_sampled(c, tr, 0.2, q0=m.q0), exact=False)


def test_summaries_without_recording_and_threads_change_nothing(arm2, ctrl) -> None:
    from boundtrack.sim.batch import MIN_MEMBERS_PER_THREAD

    rng = np.random.default_rng(5)
    members = [BatchMember(gains=gain_set(arm2, i % 4), q0=rng.normal(size=2) * 0.2)
               for i in range(2 * MIN_MEMBERS_PER_THREAD)]  # enough for two threads
    tr = bt.paper_trajectory()
    full = simulate_batch(ctrl, tr, 0.05, members, num_threads=1)
    lean = simulate_batch(ctrl, tr, 0.05, members, num_threads=2, record=False)
    assert lean.q is None and lean.tau is None
    for key in ("q_final", "v_final", "rms", "peak_torque", "samples", "success"):
        np.testing.assert_array_equal(getattr(lean, key), getattr(full, key), err_msg=key)
    with pytest.raises(bt.InputError, match="record=False"):
        lean.run(0)
    single = simulate_sampled(bt.make_controller("liu_zhu", arm2, members[7].gains), tr, 0.05,
                              q0=members[7].q0)
    np.testing.assert_array_equal(lean.q_final[7], single.q[-1])
    copies = simulate_batch(ctrl, tr, 0.3, 3, num_threads=1, record=False)
    np.testing.assert_array_equal(copies.q_final[0], copies.q_final[2])


def test_bad_batches_are_rejected(arm2, ctrl) -> None:
    tr = bt.paper_trajectory()
    with pytest.raises(bt.InputError, match="at least one member"):
        simulate_batch(ctrl, tr, 1.0, [])
    with pytest.raises(bt.InputError, match="not a BatchMember"):
        simulate_batch(ctrl, tr, 1.0, [object()])  # type: ignore[list-item]
    ur5 = bt.load_robot("ur5")
    with pytest.raises(bt.InputError, match="member 0: the plant has joints"):
        simulate_batch(ctrl, tr, 1.0, [BatchMember(plant=ur5)])
    with pytest.raises(bt.InputError, match="GiB; pass record=False"):
        simulate_batch(ctrl, tr, 1e4, 10_000)
    with pytest.raises(bt.InputError, match="substeps"):
        simulate_batch(ctrl, tr, 1.0, 2, substeps=0)
    with pytest.raises(bt.InputError, match="member 5 does not exist"):
        simulate_batch(ctrl, tr, 0.01, 2).run(5)


def test_compiled_single_runs_agree_to_1e9(arm2, monkeypatch) -> None:
    pytest.importorskip("numba")
    monkeypatch.delenv("BOUNDTRACK_NUMBA")
    tr = bt.paper_trajectory()
    members = [BatchMember(gains=gain_set(arm2, i), q0=[0.2, -0.1 * i]) for i in range(3)]
    for name in ("liu_zhu", "moreno_valenzuela"):
        c = bt.make_controller(name, arm2, gain_set(arm2, 0))
        batch = simulate_batch(c, tr, 1.0, members, num_threads=1)
        for i, m in enumerate(members):
            single = simulate_sampled(bt.make_controller(name, arm2, m.gains), tr, 1.0, q0=m.q0)
            assert_same_run(batch.run(i), single, exact=False)


def test_a_member_records_the_setting_a_run_alone_records() -> None:
    """A batched member's run carries the metadata of the setting as ``simulate_sampled``'s
    does: the joints' units (a prismatic quill in m), the URDF's path and digest, so its
    metrics use the same settling bands."""
    from pathlib import Path

    from boundtrack.analysis import metrics

    robot = bt.load_urdf(Path(__file__).parent / "data" / "scara.urdf")
    ex = bt.default_experiment(robot, duration=0.05)
    ctrl, q0 = ex.controller(), ex.initial_state()[0]
    alone = simulate_sampled(ctrl, ex.trajectory, 0.05, q0=q0)
    member = simulate_batch(ctrl, ex.trajectory, 0.05, [BatchMember(q0=q0)]).run(0)
    assert "m" in alone.metadata["joint_units"]
    for key in ("robot", "robot_source", "robot_sha256", "joint_names", "joint_units",
                "effort_limit", "friction", "controller", "trajectory"):
        assert member.metadata.get(key) == alone.metadata[key], key
    np.testing.assert_array_equal(metrics.evaluate(member).band, metrics.evaluate(alone).band)
