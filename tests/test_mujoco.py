"""boundtrack's dynamics and sampled closed loop against MuJoCo, an independent engine.

MuJoCo builds its own model from the same URDF (its own parser, its own composite-rigid-body
and recursive Newton-Euler code), so agreement checks the model boundtrack builds (joints held,
friction read, joint order) as well as the terms Pinocchio computes from it:

* M(q) against ``mj_fullM`` and C(q, v) v + G(q) against ``qfrc_bias``, to 1e-10 relative, at
  random configurations and velocities;
* the URDF's ``<dynamics damping>`` and ``friction`` against MuJoCo's ``dof_damping`` and
  ``dof_frictionloss`` (MuJoCo applies both);
* q̈ of the plant, M^-1 (tau - C v - G - F_v v), against MuJoCo's ``qacc``;
* a sampled closed loop: the tick of :class:`boundtrack.SampledController` drives MuJoCo as
  the plant, each torque held over the period, and the joint trajectory matches
  :func:`boundtrack.sim.sampled.simulate_sampled` to 1e-8 rad at every tick.

The MuJoCo model: the URDF with its ``<visual>``/``<collision>`` elements removed, the joints
boundtrack holds (locked fingers, mimic groups) made fixed at boundtrack's values, and
``<compiler fusestatic="false" inertiafromgeom="false" balanceinertia="false"/>`` so MuJoCo
keeps every body and the URDF's inertias as given; contacts and joint limits are disabled
(boundtrack enforces neither in its plant).

Why the closed loop agrees to rounding: with ``opt.integrator = RK4``, ``mj_step`` runs
``mj_RungeKutta(m, d, 4)``, the classical tableau (stages at 1/2, 1/2, 1; weights 1/6, 1/3,
1/3, 1/6), each stage a full forward pass, so the joint damping (``qfrc_passive = -b v``) is
explicit, evaluated at the stage's velocity, and ``qfrc_applied`` is constant over the step.
That is boundtrack's plant step (:mod:`boundtrack.sim.plant`: classical RK4 of
(v, aba(q, v, tau - F_v v))), so the two differ only by floating-point rounding (below
1e-15 rad after 500 ticks here); 1e-8 rad leaves room for its growth, and dropping F_v from our
plant moves the trajectory by far more (checked below). Two MuJoCo paths would not match:
``mj_step1`` / ``mj_step2`` integrate with Euler even when RK4 is selected (checked with
MuJoCo 4.1: one split step equals one Euler step), and MuJoCo's Euler integrator treats joint
damping implicitly ((M + h D) on the left, MuJoCo's "Numerical integration" documentation), an
O(h) difference of method, not of model.

Dry friction: MuJoCo's ``frictionloss`` is a constraint (a bound on the friction force, so a
joint sticks exactly), boundtrack's plant the smooth F_c tanh(v / v_s); the two are different
models by design, so the xArm7's closed loop runs with F_c = 0 on our side and ``frictionloss``
disabled in MuJoCo, and checks its strong viscous friction (2-10 N.m.s/rad) instead.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import boundtrack as bt
from boundtrack.model import dynamics

mujoco = pytest.importorskip("mujoco")

pytestmark = pytest.mark.slow

DATA = Path(__file__).parent / "data"
SAMPLES = 25  # random (q, v) per arm
DURATION, RATE = 0.5, 1000.0  # closed loop [s], [Hz]

#: The arms compared: how boundtrack loads each, and the joints it must hold {joint: value}
#: (the Panda's fingers at 0 m; the mimic arm's finger1 at 0 m with finger2 = 1.5 finger1 +
#: 0.01 m, the relation its URDF gives).
ARMS = {
    "direct_drive_2dof": (lambda **kw: bt.load_robot("direct_drive_2dof", **kw), {}),
    "ur5": (lambda **kw: bt.load_robot("ur5", **kw), {}),
    "panda": (lambda **kw: bt.load_robot("panda", **kw),
              {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}),
    "xarm7": (lambda **kw: bt.load_robot("xarm7", **kw), {}),
    "mimic_gripper_arm": (lambda **kw: bt.load_urdf(DATA / "mimic_gripper_arm.urdf", **kw),
                          {"finger1": 0.0, "finger2": 0.01}),
}


@dataclass
class Engine:
    """A MuJoCo model of one of our robots, and where each of our joints sits in it."""

    model: object
    data: object
    iq: np.ndarray  # index in qpos of each of robot.joint_names
    iv: np.ndarray  # index in qvel / qfrc_* of each


def hold_fixed(joint: ET.Element, value: float) -> None:
    """Turn a URDF joint into a fixed one at ``value`` [rad or m]: its origin takes the joint's
    motion (a shift along the axis, or a turn about it)."""
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()])
    rot = Rotation.from_euler("xyz", [float(x) for x in origin.get("rpy", "0 0 0").split()])
    axis_el = joint.find("axis")
    axis = np.array([float(x) for x in (axis_el.get("xyz") if axis_el is not None
                                        else "1 0 0").split()])
    axis /= np.linalg.norm(axis)
    if joint.get("type") == "prismatic":
        origin.set("xyz", " ".join(repr(float(x)) for x in xyz + rot.apply(value * axis)))
    elif value != 0.0:  # revolute or continuous: URDF rpy is extrinsic x-y-z
        turned = rot * Rotation.from_rotvec(value * axis)
        origin.set("rpy", " ".join(repr(float(x)) for x in turned.as_euler("xyz")))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "dynamics", "mimic", "calibration", "safety_controller"):
        for el in joint.findall(tag):
            joint.remove(el)


def mujoco_urdf(robot: bt.Robot, folder: Path) -> Path:
    """A copy of the robot's URDF for MuJoCo: no meshes or shapes, the held joints fixed at
    boundtrack's values, MuJoCo's compiler told to keep bodies and inertias as written."""
    tree = ET.parse(robot.source)
    root = tree.getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for joint in root.iter("joint"):
        if joint.get("name") in robot.locked_joints:
            hold_fixed(joint, robot.locked_joints[joint.get("name")])
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", fusestatic="false", inertiafromgeom="false",
                  balanceinertia="false")
    path = folder / f"{robot.name}_mujoco.urdf"
    tree.write(path)
    return path


def engine(robot: bt.Robot, folder: Path, *, timestep: float | None = None,
           frictionloss: bool = True) -> Engine:
    """MuJoCo's model of ``robot`` (contacts and limits off), its joints mapped by name."""
    m = mujoco.MjModel.from_xml_path(str(mujoco_urdf(robot, folder)))
    flags = mujoco.mjtDisableBit
    m.opt.disableflags |= flags.mjDSBL_CONTACT | flags.mjDSBL_LIMIT
    if not frictionloss:
        m.opt.disableflags |= flags.mjDSBL_FRICTIONLOSS
    if timestep is not None:
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        m.opt.timestep = timestep
    # MuJoCo has exactly our joints (nothing held is left moving, no mimic equality) and gravity
    names = sorted(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt))
    assert names == sorted(robot.joint_names)
    assert (m.nv, m.neq) == (robot.nv, 0)
    np.testing.assert_array_equal(m.opt.gravity, robot.model.gravity.linear)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.joint_names]
    return Engine(m, mujoco.MjData(m), m.jnt_qposadr[ids], m.jnt_dofadr[ids])


def random_states(robot: bt.Robot, rng: np.random.Generator) -> list[tuple[np.ndarray, ...]]:
    """(theta [rad or m], v [rad/s or m/s], tau [N.m or N]) within the joint limits."""
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    vmax = np.minimum(robot.velocity_limit, 3.0)
    return [(rng.uniform(lo, hi), rng.uniform(-vmax, vmax),
             rng.uniform(-robot.effort_limit, robot.effort_limit)) for _ in range(SAMPLES)]


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("mujoco")


@pytest.mark.parametrize("arm", list(ARMS))
def test_dynamics_terms_match_mujoco(arm: str, folder: Path) -> None:
    load, held = ARMS[arm]
    robot = load()
    assert robot.locked_joints == held
    eng = engine(robot, folder)
    m, d, iq, iv = eng.model, eng.data, eng.iq, eng.iv
    # the URDF's friction, read by both: MuJoCo applies damping and frictionloss
    np.testing.assert_array_equal(m.dof_damping[iv], robot.friction)
    np.testing.assert_array_equal(m.dof_frictionloss[iv], robot.coulomb)
    assert robot.has_coulomb == (arm == "xarm7")  # the dry-friction check is not vacuous
    worst = {"M": 0.0, "Cv+G": 0.0, "qacc": 0.0}
    full = np.zeros((m.nv, m.nv))
    for theta, v, tau in random_states(robot, np.random.default_rng(7)):
        q = robot.configuration(theta)
        d.qpos[iq], d.qvel[iv], d.qfrc_applied[iv] = theta, v, tau
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, full)
        ours = dynamics.mass_matrix(robot, q)
        worst["M"] = max(worst["M"], np.abs(full[np.ix_(iv, iv)] - ours).max() / np.abs(ours).max())
        # C(q, v) v + G(q) = RNEA at zero acceleration = feedforward(q, v, 0) - F_v v
        bias = dynamics.feedforward(robot, q, v, np.zeros(robot.nv)) - robot.friction * v
        scale = max(np.abs(bias).max(), 1.0)  # relative to the largest entry, or to 1 N.m
        worst["Cv+G"] = max(worst["Cv+G"], np.abs(d.qfrc_bias[iv] - bias).max() / scale)
        if not robot.has_coulomb:  # frictionloss is a constraint in MuJoCo (module docstring)
            acc = dynamics.forward_dynamics(robot, q, v, tau)
            scale = max(np.abs(acc).max(), 1.0)
            worst["qacc"] = max(worst["qacc"], np.abs(d.qacc[iv] - acc).max() / scale)
    assert max(worst.values()) <= 1e-10, worst


def mujoco_closed_loop(eng: Engine, controller: bt.TrackingController, exp: bt.Experiment,
                       substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) at every tick of boundtrack's sampled controller driving MuJoCo as the plant,
    each tick's torque applied as ``qfrc_applied`` over ``substeps`` RK4 steps of MuJoCo."""
    m, d, iq, iv = eng.model, eng.data, eng.iq, eng.iv
    ctrl = bt.SampledController(controller, exp.trajectory, RATE, filter_init=exp.filter_init,
                                clip=exp.clip, horizon=DURATION)
    n_ticks = int(round(DURATION * RATE))
    d.qpos[iq], d.qvel[iv] = exp.q0, 0.0
    qs, vs = np.empty((n_ticks + 1, len(iq))), np.empty((n_ticks + 1, len(iq)))
    for k in range(n_ticks + 1):
        qs[k], vs[k] = d.qpos[iq], d.qvel[iv]
        d.qfrc_applied[iv] = ctrl.compute(k / RATE, qs[k].copy())
        if k < n_ticks:
            mujoco.mj_step(m, d, substeps)
    return qs, vs


# the xArm7 with its dry friction left out on both sides (module docstring)
LOOP_ARMS = {"direct_drive_2dof": {}, "ur5": {}, "panda": {}, "xarm7": {"coulomb": 0.0}}


@pytest.mark.parametrize("arm", list(LOOP_ARMS))
def test_sampled_closed_loop_matches_mujoco_as_plant(arm: str, folder: Path) -> None:
    robot = ARMS[arm][0](**LOOP_ARMS[arm])
    assert not robot.has_coulomb
    exp = bt.default_experiment(robot)
    # one RK4 step per 1 kHz period; the xArm7's light wrist under 2 N.m.s/rad needs the
    # default experiment's substeps for a stable RK4 (both engines get the same steps)
    substeps = exp.substeps
    assert substeps == 1 or arm == "xarm7"
    controller = exp.controller()
    run = bt.simulate_sampled(controller, exp.trajectory, DURATION, rate=RATE,
                              substeps=substeps, q0=exp.q0, filter_init=exp.filter_init,
                              clip=exp.clip)
    eng = engine(robot, folder, timestep=1.0 / RATE / substeps, frictionloss=False)
    q, v = mujoco_closed_loop(eng, controller, exp, substeps)
    assert q.shape == run.q.shape
    # the loop does something: the arm moves and the torques are not small
    assert np.ptp(run.q, axis=0).max() > 0.05
    assert np.abs(run.tau).max() > 1.0
    np.testing.assert_allclose(q, run.q, rtol=0, atol=1e-8)
    np.testing.assert_allclose(v, run.v, rtol=0, atol=1e-8)


def test_closed_loop_comparison_resolves_the_viscous_friction(folder: Path) -> None:
    """The 1e-8 rad check would catch a plant without F_v: on the paper's arm (F_v = diag{2.5,
    0.2} N.m.s/rad), MuJoCo's run and a run whose plant drops F_v differ by far more."""
    robot = bt.load_robot("direct_drive_2dof")
    frictionless = bt.load_robot("direct_drive_2dof", friction={"joint1": 0.0, "joint2": 0.0})
    exp = bt.default_experiment(robot)
    controller = exp.controller()
    wrong = bt.simulate_sampled(controller, exp.trajectory, DURATION, rate=RATE, q0=exp.q0,
                                filter_init=exp.filter_init, clip=exp.clip, plant=frictionless)
    eng = engine(robot, folder, timestep=1.0 / RATE, frictionloss=False)
    q, _ = mujoco_closed_loop(eng, controller, exp, 1)
    assert np.abs(q - wrong.q).max() > 1e-4
