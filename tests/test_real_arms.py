"""Arms as their URDFs describe them: mimic joints, prismatic units, certificates within the joint
limits, names that resolve to the right files, effort limits for arms without one.

The URDFs in tests/data are small hand-written arms whose numbers are checked by hand here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import boundtrack as bt
from boundtrack.model.load import robot_from_model

DATA = Path(__file__).parent / "data"
G = 9.81  # [m/s^2], Pinocchio's default gravity


# ----------------------------------------------------------------------------------------------
# mimic joints


def _mimic_arm_gravity(q1: float, q2: float, s1: float, s2: float) -> np.ndarray:
    """G(q) [N.m] of tests/data/mimic_gripper_arm.urdf by hand, from the potential energy.

    In the x-z plane a body at distance d along a link at angle a (about y) is at height
    -d sin a. Heights: upper COM -0.5 sin a (2 kg); fore COM -sin a - 0.25 sin b (1 kg);
    finger1 -sin a - 0.5 sin b + s1 cos b; finger2 -sin a - (0.5 + s2) sin b (0.1 kg each), with
    a = q1, b = q1 + q2. G = dV/dq, V = g sum m z.
    """
    a, b = q1, q1 + q2
    ca, cb, sb = np.cos(a), np.cos(b), np.sin(b)
    g2 = -(1.0 * 0.25 * cb + 0.1 * (0.5 * cb + s1 * sb) + 0.1 * (0.5 + s2) * cb)
    g1 = -(2.0 * 0.5 * ca + (1.0 + 0.1 + 0.1) * ca) + g2
    return G * np.array([g1, g2])


def test_mimic_follower_is_held_with_its_leader_never_actuated() -> None:
    path = DATA / "mimic_gripper_arm.urdf"
    r = bt.load_urdf(path)
    # the follower finger2 is not a joint of the robot; the group is held (finger1 at 0 clipped
    # into [0, 0.04] m, finger2 at 1.5 x 0 + 0.01 m)
    assert r.nv == 2 and r.joint_names == ["shoulder", "elbow"]
    assert r.locked_joints == {"finger1": 0.0, "finger2": pytest.approx(0.01)}
    assert r.mimic == {"finger2": ("finger1", 1.5, 0.01)}
    assert "finger2 = 0.01 m (mimics finger1" in r.describe()

    # held where the leader is put: finger2 = 1.5 x 0.02 + 0.01 = 0.04 m
    r = bt.load_urdf(path, locked_joints={"finger1": 0.02})
    assert r.locked_joints["finger2"] == pytest.approx(0.04)
    for q in ([0.3, -0.5], [-1.2, 2.0], [0.0, 0.0]):
        got = pin.computeGeneralizedGravity(r.model, r.data, np.array(q))
        np.testing.assert_allclose(got, _mimic_arm_gravity(*q, s1=0.02, s2=0.04), atol=1e-12)
    # hand value at (0.3, -0.5): -2.448286 x 9.81 on the shoulder
    got = pin.computeGeneralizedGravity(r.model, r.data, np.array([0.3, -0.5]))
    assert got[0] == pytest.approx(-24.01769, abs=1e-4)

    # a follower value that contradicts its leader names both and the fix
    with pytest.raises(bt.ModelError, match="'finger2' mimics 'finger1'.*leave 'finger2' out"):
        bt.load_urdf(path, locked_joints={"finger1": 0.02, "finger2": 0.01})
    # a Pinocchio mimic model (followers outside nv) is refused, not half-supported
    with pytest.raises(bt.ModelError, match="'finger2' is a Pinocchio mimic joint"):
        robot_from_model(pin.buildModelFromUrdf(str(path), mimic=True), name="m", source="m")


# ----------------------------------------------------------------------------------------------
# prismatic joints carry their own units


def test_scara_quill_is_reported_in_metres_and_newtons(tmp_path: Path, capsys) -> None:
    from boundtrack.analysis import metrics
    from boundtrack.cli.main import main
    from boundtrack.sim.run import Run

    path = DATA / "scara.urdf"
    r = bt.load_urdf(path)
    assert r.position_units == ["rad", "rad", "m"]
    assert r.velocity_units == ["rad/s", "rad/s", "m/s"]
    assert r.effort_units == ["N.m", "N.m", "N"]
    assert r.friction_units == ["N.m.s/rad", "N.m.s/rad", "N.s/m"]
    text = r.describe()
    assert "quill: tau_M = 100 N, f_v = 5 N.s/m, [0.000, 0.200] m, |qdot| <= 0.5 m/s" in text
    assert "j1: tau_M = 40 N.m, f_v = 0.1 N.m.s/rad, [-2.500, 2.500] rad" in text
    # joints about the vertical: gravity loads only the quill, with m g = 1.5 x 9.81 N
    for q in ([0.3, -1.0, 0.05], [2.0, 1.0, 0.2]):
        got = pin.computeGeneralizedGravity(r.model, r.data, np.array(q))
        np.testing.assert_allclose(np.abs(got), [0.0, 0.0, 1.5 * G], atol=1e-12)

    out = tmp_path / "scara.npz"
    assert main(["track", "--robot", str(path), "--duration", "2", "--no-progress",
                 "--out", str(out)]) == 0
    lines = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines() if ln.strip()}
    quill, j1 = lines["quill"], lines["j1"]
    assert quill.count(" m") == 3  # overshoot, RMS and final error in metres
    assert " N " in quill and "deg" not in quill and "N.m" not in quill
    assert j1.count("deg") == 3 and "N.m" in j1
    assert "K_p [N.m; N on quill]" in lines["K_p"]
    assert bt.load_run(out).metadata["joint_units"] == ["rad", "rad", "m"]

    # the settling band is per unit: e = exp(-t) leaves 0.02 deg at ln(1 / 0.02 deg) s and
    # 1e-4 m at ln(1e4) s
    t = np.linspace(0.0, 12.0, 120001)
    e = np.stack([np.exp(-t), np.exp(-t)], axis=1)
    z = np.zeros_like(e)
    run = Run(t=t, q=z, v=z, q_des=e, qd_des=z, e=e, xi=z, tau=z,
              metadata={"joint_units": ["rad", "m"]})
    m = metrics.evaluate(run)
    np.testing.assert_allclose(m.band, [np.deg2rad(0.02), 1e-4])
    np.testing.assert_allclose(m.adjusting_time, [np.log(1 / np.deg2rad(0.02)), np.log(1e4)],
                               atol=2e-4)


# ----------------------------------------------------------------------------------------------
# names load the arm they name


def _urdf_mass(path: str) -> float:
    """Sum of the <mass value> of a URDF's links, read from the XML (not through Pinocchio)."""
    import xml.etree.ElementTree as ET

    return sum(float(m.get("value")) for m in ET.parse(path).getroot().iter("mass"))


def _model_mass(robot: bt.Robot) -> float:
    return float(sum(robot.model.inertias[j].mass for j in range(robot.model.njoints)))


def test_names_resolve_to_their_own_arm(tmp_path: Path, monkeypatch, capsys) -> None:
    from boundtrack.cli.main import main
    from boundtrack.model import catalog

    # ur3 is the UR3's own file, not the UR5 example-robot-data's loader gives that name
    ur3, ur5 = bt.load_robot("ur3"), bt.load_robot("ur5")
    assert Path(ur3.source).name == "ur3_robot.urdf"
    assert _model_mass(ur3) == pytest.approx(_urdf_mass(ur3.source), abs=1e-9)
    assert _urdf_mass(ur3.source) < _urdf_mass(ur5.source) - 5.0  # a lighter arm than the UR5
    with pytest.raises(bt.ModelError, match="maps 'ur3' to the same loader as ur5"):
        catalog._erd_loader_urdf("ur3")

    # the SO-ARM desk arms: fixed-base from their URDF, gripper locked, listed
    for name in ("so100", "so101"):
        assert name in catalog.ARMS
        r = bt.load_robot(name)
        assert r.nv == 5 and "gripper" in r.locked_joints
        assert r.model.joints[1].shortname().startswith("JointModelR")  # no free flyer at root
        assert r.joint_names[0] == "shoulder_pan"

    # a folder called ur5 in the working folder does not shadow the catalog's ur5
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ur5").mkdir()
    assert Path(bt.load_robot("ur5").source).name == "ur5_robot.urdf"
    with pytest.raises(bt.ModelError, match="is a folder, not a URDF file"):
        bt.load_robot("./ur5")

    # a run of the SO-100 made from its URDF path views without --package-dir: package:// is
    # resolved from the URDF's own tree
    urdf = catalog.erd_robots_dir("so_arm_description/urdf/so100.urdf")
    urdf = urdf / "so_arm_description/urdf/so100.urdf"
    assert bt.load_urdf(urdf, load_visuals=True).visual_model.ngeoms > 0
    assert main(["track", "--robot", str(urdf), "--duration", "0.1", "--no-progress",
                 "--out", "so100.npz"]) == 0
    assert main(["view", "so100.npz", "--html", "so100.html"]) == 0
    assert (tmp_path / "so100.html").stat().st_size > 100_000


# ----------------------------------------------------------------------------------------------
# effort limits from the command line; a TOML file with only [robot]


def test_effort_limit_option_and_robot_only_experiment(tmp_path: Path, capsys) -> None:
    import re

    from boundtrack.cli.main import main
    from boundtrack.experiment.config import default_experiment, load_experiment

    text = Path(bt.model_path("direct_drive_2dof")).read_text()
    bare = tmp_path / "no_effort.urdf"
    bare.write_text(re.sub(r' effort="[^"]*"', ' effort="0"', text))
    out = tmp_path / "run.npz"
    args = ["track", "--robot", str(bare), "--duration", "0.5", "--no-progress", "--out", str(out)]
    assert main(args) == 2  # no effort limit: refused, naming the option
    assert "effort_limit" in capsys.readouterr().err
    assert main(args + ["--effort-limit", "joint1=150,joint2=15"]) == 0
    assert bt.load_run(out).metadata["effort_limit"] == [150.0, 15.0]
    assert main(args + ["--effort-limit", "90"]) == 0
    assert bt.load_run(out).metadata["effort_limit"] == [90.0, 90.0]
    # a table that leaves a joint out keeps that joint's URDF limit (joint1: 120 N.m)
    named = ["track", "--robot", "direct_drive_2dof", "--duration", "0.5", "--no-progress",
             "--out", str(out), "--effort-limit", "joint2=12.5"]
    assert main(named) == 0
    assert bt.load_run(out).metadata["effort_limit"] == [120.0, 12.5]
    capsys.readouterr()
    assert main(["certify", "--robot", "direct_drive_2dof", "--effort-limit", "200,30"]) == 0
    table = capsys.readouterr().out
    assert re.search(r"^joint1 .* 200 +N\.m", table, re.M) and re.search(r"^joint2 .* 30 +N\.m",
                                                                            table, re.M)
    with pytest.raises(SystemExit) as bad:  # argparse names the option and the forms
        main(["track", "--robot", "direct_drive_2dof", "--effort-limit", "a=b=c"])
    assert bad.value.code == 2 and "joint=value pairs" in capsys.readouterr().err

    # a file with only [robot] is the arm's default experiment
    toml = tmp_path / "only_robot.toml"
    toml.write_text('[robot]\nname = "direct_drive_2dof"\n')
    ex, ref = load_experiment(toml), default_experiment("direct_drive_2dof")
    assert ex.trajectory.describe() == ref.trajectory.describe()
    for key in ("kp", "kd", "ke", "kxi", "u"):
        np.testing.assert_array_equal(getattr(ex.gains, key), getattr(ref.gains, key))
    np.testing.assert_array_equal(ex.q0, ref.q0)
    assert (ex.filter_init, ex.margin) == (ref.filter_init, ref.margin)
    assert main(["track", str(toml), "--duration", "0.5", "--no-progress", "--out",
                 str(out)]) == 0


# ----------------------------------------------------------------------------------------------
# the certificate within the joint limits


def test_gravity_bound_within_the_limits_is_sound_and_tight(tmp_path: Path, capsys) -> None:
    from boundtrack.analysis.certificate import LIMITS_REGION, certify, model_bounds
    from boundtrack.analysis.gravity_box import gravity_bound_in_box
    from boundtrack.cli.main import main
    from boundtrack.experiment.config import load_experiment

    # the paper's arm, G1 = 48.02 sin q1 + 1.96 sin(q1 + q2), G2 = 1.96 sin(q1 + q2): on the box
    # q1 in [0, 0.5], q2 in [-0.3, 0.3] both grow with q1 and q2, so the maxima are at the corner
    arm2 = bt.load_robot("direct_drive_2dof")
    box = gravity_bound_in_box(arm2, np.array([0.0, -0.3]), np.array([0.5, 0.3]))
    exact = np.array([48.02 * np.sin(0.5) + 1.96 * np.sin(0.8), 1.96 * np.sin(0.8)])
    assert np.all(box.bound >= exact) and np.all(box.bound <= 1.011 * exact)
    # over its +-2 pi limits: 48.02 + 1.96 (both sines at 1), the all-configuration maximum
    np.testing.assert_allclose(model_bounds(arm2, within_limits=True).G, [49.98, 1.96],
                               rtol=1e-9)

    # an elbow that only folds: the shoulder carries g |(3 + cos q2, sin q2)| <= 9.81 sqrt(10 +
    # 6 cos 2.6) inside the limits, 9.81 x 4 stretched out
    folded = bt.load_urdf(DATA / "folded_arm.urdf")
    inside, everywhere = 9.81 * np.sqrt(10 + 6 * np.cos(2.6)), 9.81 * 4.0
    np.testing.assert_allclose(model_bounds(folded).G[0], everywhere, rtol=1e-9)
    g_box = model_bounds(folded, within_limits=True)
    assert g_box.region == LIMITS_REGION
    assert inside <= g_box.G[0] <= 1.011 * inside

    # never below a sampled value: random sub-boxes of arms with continuous joints (Kinova) and
    # a long chain (Panda), with a small budget (which only loosens the bound)
    rng = np.random.default_rng(3)
    for name in ("kinova", "panda"):
        r = bt.load_robot(name)
        lo0 = np.where(np.isfinite(r.lower), r.lower, -np.pi)
        hi0 = np.where(np.isfinite(r.upper), r.upper, np.pi)
        for _ in range(2):
            a, b = rng.uniform(lo0, hi0), rng.uniform(lo0, hi0)
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            bound = gravity_bound_in_box(r, lo, hi, max_boxes=60).bound
            samples = np.vstack((rng.uniform(lo, hi, size=(3000, r.nv)), lo, hi))
            G = np.array([pin.computeGeneralizedGravity(r.model, r.data, r.configuration(t))
                          for t in samples])
            assert np.all(np.abs(G).max(axis=0) <= bound), name

    # the default experiment finds no room over all configurations, certifies within the
    # limits and says so; the run checks that q stayed inside them
    urdf = str(DATA / "folded_arm.urdf")
    assert main(["certify", "--robot", urdf]) == 0
    out = capsys.readouterr().out
    assert "region certified: the joint-limit box" in out
    assert "gravity on joint 'shoulder': 39.24 N.m" in out and "while q stays inside" in out
    assert main(["track", "--robot", urdf, "--duration", "1", "--no-progress", "--out",
                 str(tmp_path / "f.npz")]) == 0
    assert "q stayed inside the joint limits" in capsys.readouterr().out
    # no gains at all: exit 1, naming what takes the torque and what would help
    assert main(["certify", "--robot", urdf, "--effort-limit", "shoulder=15"]) == 1
    err = capsys.readouterr().err
    assert "gravity on joint 'shoulder'" in err and "of the 13.5 N.m it may use" in err
    assert "larger effort limit" in err

    # the TOML key, and the API
    toml = tmp_path / "box.toml"
    toml.write_text(f'[robot]\npath = "{urdf}"\n[trajectory]\ntype = "sinusoid"\n'
                    'center = [0.0, 2.8]\namplitude = 0.1\nomega = 1.0\n'
                    '[gains]\nkp = 1.0\nkd = 0.5\n[certify]\nwithin_limits = true\n')
    ex = load_experiment(toml)
    assert ex.within_limits and "within_limits = true" in ex.to_toml()
    cert = certify(ex.controller(), ex.trajectory, 5.0, within_limits=True)
    assert cert.region == LIMITS_REGION and cert.certified
    assert not certify(ex.controller(), ex.trajectory, 5.0).certified  # 39.24 N.m > 30 N.m


# ----------------------------------------------------------------------------------------------
# mobile manipulators: the base and the other non-arm joints locked by default


def test_tiago_wheels_and_other_non_arm_joints_are_locked_and_listed(capsys) -> None:
    import xml.etree.ElementTree as ET

    from boundtrack.cli.main import main
    from boundtrack.model.catalog import urdf_file

    r = bt.load_robot("tiago")
    # the URDF's 48 moving joints, read from its XML: the arm is arm_1_joint ... arm_7_joint,
    # the other 41 (2 wheels, the torso lift, 2 head joints, 36 hand joints) are held
    moving = [j.get("name") for j in ET.parse(urdf_file("tiago")).getroot().findall("joint")
              if j.get("type") in ("revolute", "continuous", "prismatic")]
    arm = [f"arm_{i}_joint" for i in range(1, 8)]
    assert len(moving) == 48 and r.joint_names == arm
    assert set(r.locked_joints) == set(moving) - set(arm)
    assert r.locked_joints["wheel_left_joint"] == 0.0 == r.locked_joints["wheel_right_joint"]
    assert r.locked_joints["torso_lift_joint"] == 0.0  # [m], 0 is its lower limit
    labels = r.locked_labels()
    assert "wheel_left_joint = 0 rad (wheel: not part of the arm)" in labels
    assert "torso_lift_joint = 0 m (torso: not part of the arm)" in labels
    # the held joints are the full model's at those values: same gravity on the arm
    full = pin.buildModelFromUrdf(r.source)
    theta = r.default_posture()
    q_full = pin.neutral(full)
    for i, j in enumerate(arm):
        q_full[full.joints[full.getJointId(j)].idx_q] = theta[i]
    g_full = pin.computeGeneralizedGravity(full, full.createData(), q_full)
    v_arm = [full.joints[full.getJointId(j)].idx_v for j in arm]
    g_arm = pin.computeGeneralizedGravity(r.model, r.data, r.configuration(theta))
    np.testing.assert_allclose(g_arm, g_full[v_arm], atol=1e-9)
    # locked_joints={} keeps every joint; an arm on a fixed base locks nothing by this rule
    assert bt.load_robot("tiago", locked_joints={}).nv == 48
    assert bt.load_robot("ur5").locked_joints == {}

    assert main(["robots"]) == 0
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("tiago ")][0]
    assert row.split()[1] == "7" and "locked: 2 wheel, torso, 2 head, 36 hand joints" in row
    assert "f_c <= 1 N.m" in row
    assert main(["robots", "tiago"]) == 0
    assert "wheel_right_joint = 0 rad (wheel: not part of the arm)" in capsys.readouterr().out


# ----------------------------------------------------------------------------------------------
# the default experiment's RK4 substeps: on the effective inertia, at most 64


def test_substeps_cap_refuses_a_light_damped_joint_naming_it(tmp_path: Path, capsys) -> None:
    from boundtrack.cli.main import main
    from boundtrack.experiment.config import default_experiment

    path = DATA / "light_rotor.urdf"
    # by hand (the file's comment): m = 7.5e-6 kg.m^2, f_v / m = 0.31 / 7.5e-6 = 41333 1/s,
    # so f_v / m h <= 0.5 asks for ceil(41333 / 500) = 83 substeps at 1 kHz; on M22 = 1e-5 it
    # would have been 62, under the cap
    with pytest.raises(bt.ModelError) as info:
        default_experiment(str(path))
    msg = str(info.value)
    assert "joint 'rotor'" in msg and "m = 7.5e-06 kg.m^2" in msg
    assert "f_v / m = 4.133e+04 1/s" in msg and "needs 83 RK4 substeps" in msg
    assert "at most 64" in msg and "locked_joints = { rotor = 0.0 }" in msg
    # at most the friction 64 substeps follow: 0.5 x 64 x 1000 x 7.5e-6 = 0.24, rounded down
    assert "friction = { hub = 0.0, rotor = 0.239 }" in msg
    # the CLI: exit 2 with the message, before any simulation
    assert main(["track", "--robot", str(path), "--no-progress", "--out",
                 str(tmp_path / "r.npz")]) == 2
    assert "joint 'rotor'" in capsys.readouterr().err and not (tmp_path / "r.npz").exists()
    # certify runs nothing: the cap is no reason to refuse it, and the experiment it designs
    # carries the 83 substeps a run of it needs
    assert default_experiment(str(path), for_runs=False).substeps == 83
    designed = tmp_path / "designed.toml"
    assert main(["certify", "--robot", str(path), "--design", "--out", str(designed)]) == 0
    assert "substeps = 83" in designed.read_text()
    capsys.readouterr()
    # the README's `boundtrack certify --robot tiago_no_hand --within-limits`: its arm_7_joint
    # needs 504 substeps, and it is certified all the same
    assert main(["certify", "--robot", "tiago_no_hand", "--within-limits"]) == 0
    assert "while q stays inside the joint limits" in capsys.readouterr().out

    # what it proposes works: 0.239 / 7.5e-6 / 500 = 63.7 -> 64 substeps; the rotor locked, the
    # hub alone has no friction -> 1
    ex = default_experiment(bt.load_urdf(path, friction={"hub": 0.0, "rotor": 0.239}))
    assert ex.substeps == 64
    toml = tmp_path / "locked.toml"
    toml.write_text(f'[robot]\npath = "{path}"\nlocked_joints = {{ rotor = 0.0 }}\n')
    assert main(["track", str(toml), "--duration", "0.2", "--no-progress", "--out",
                 str(tmp_path / "l.npz")]) == 0
    assert bt.load_run(tmp_path / "l.npz").dof == 1


# ----------------------------------------------------------------------------------------------
# the default start offset is in the joint's own unit


def test_default_offset_is_in_each_joints_unit(tmp_path: Path) -> None:
    from boundtrack.experiment.config import default_experiment

    text = (DATA / "scara.urdf").read_text()
    # quill range 0.2 m: min(0.02, 0.02) m; 0.1 m: a tenth, 0.01 m; 1 m: 0.02 m. The default
    # trajectory starts at the middle of each range (j1, j2: 0 rad; the quill: half its range)
    # and the offset points down from there: q(0) = q_d(0) - (0.1 rad, 0.1 rad, d)
    for upper, d in ((0.2, 0.02), (0.1, 0.01), (1.0, 0.02)):
        path = tmp_path / f"scara_{upper}.urdf"
        path.write_text(text.replace('lower="0" upper="0.2"', f'lower="0" upper="{upper}"'))
        ex = default_experiment(str(path))
        qd0 = ex.trajectory.evaluate(0.0)[0]
        np.testing.assert_allclose(qd0, [0.0, 0.0, upper / 2], atol=1e-12)
        np.testing.assert_allclose(ex.q0 - qd0, [-0.1, -0.1, -d], atol=1e-12)


def test_lock_on_the_command_line_adds_to_the_arms_own_locks(tmp_path: Path, capsys) -> None:
    import tomllib

    from boundtrack.cli.main import main as cli

    out = tmp_path / "panda.toml"
    assert cli(["track", "--robot", "panda", "--lock", "panda_joint7=0.25", "--duration", "0.05",
                "--out", str(tmp_path / "run.npz"), "--write-config", str(out),
                "--no-progress"]) == 0
    locked = tomllib.loads(out.read_text())["robot"]["locked_joints"]
    assert locked == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0,
                      "panda_joint7": 0.25}
    ex = bt.load_experiment(out)
    assert ex.robot.nv == 6 and "panda_joint7" not in ex.robot.joint_names
    # the written file loads the same arm; a lock given to a file joins the file's own
    capsys.readouterr()
    assert cli(["certify", str(out), "--lock", "panda_joint6=1.5"]) == 2
    assert "the trajectory has 6 joints, robot panda has 5" in capsys.readouterr().err
    assert cli(["certify", "--robot", "ur5", "--lock", "wrist_9=0"]) == 2
    assert "cannot lock joint 'wrist_9': no such joint" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:  # refused by the option's own parser
        cli(["certify", "--robot", "ur5", "--lock", "0.5"])
    assert stop.value.code == 2
    assert "'0.5' is not joint=value pairs [rad or m]" in capsys.readouterr().err
