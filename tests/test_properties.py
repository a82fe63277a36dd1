"""Property-based tests (Hypothesis): the torque guarantee under fire, and physical invariants.

The guarantee. For every bounded instance of Eq. (14) (liu_zhu, msc, loria_nijmeijer,
moreno_valenzuela) on the 2-DOF arm, UR5 and Panda (fingers locked), at random configurations q,
desired velocities and accelerations, random gains and huge position errors e and filter outputs
xi (up to +-1e300 and +-inf), each joint's torque obeys the strict bound of property iii)/Eq. (15)

    |tau_i| <= |feedforward_i + f_vi qd_dot_i| + (k_pi + k_di) p

up to floating-point rounding (``ROUNDING``, 8 ulp of the bound). Hypothesis draws batches of
states (its seed, the error magnitudes and the gains); each batch is evaluated vectorized with the
controller's own ``feedback`` and ``boundtrack.model.dynamics.feedforward``, and a few states
of every
batch are checked against ``TrackingController.torque`` itself. The slow suite (``pytest -m
slow``) tries at least 100,000 states per robot and controller; the default run a fast subset.
Both report their figures (states tried, violations found) at the end of the pytest output.

Invariants. At random states: M symmetric positive definite, Mdot - 2C skew-symmetric (central
finite differences), RNEA = M a + C v + G. The passive arm (tau = 0, F_v = 0), simulated by
boundtrack's continuous-time LSODA at its default tolerances (rtol 1e-10, atol 1e-12), conserves
the energy T + V (Pinocchio's computeKineticEnergy / computePotentialEnergy) to
``ENERGY_RTOL`` of the largest kinetic energy of the run.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import boundtrack as bt
from boundtrack.control.law import TrackingController
from boundtrack.model.dynamics import coriolis_matrix, feedforward, gravity, mass_matrix

BOUNDED = ("liu_zhu", "msc", "loria_nijmeijer", "moreno_valenzuela")
ROBOTS = ("direct_drive_2dof", "ur5", "panda")
#: Relative slack of the bound for floating-point rounding (8 ulp).
ROUNDING = 8 * np.finfo(float).eps
#: States per Hypothesis example (one vectorized batch).
BATCH = 2048
#: States per Hypothesis example of the certified suite (each example designs and certifies gains).
CERTIFIED_BATCH = 4096
#: States per robot and controller: slow suite, default run.
SLOW_STATES, FAST_STATES = 100_000, 4 * BATCH
#: Energy drift allowed for the passive arm, relative to the run's largest kinetic energy.
ENERGY_RTOL = 1e-6


@pytest.fixture(scope="module")
def robots() -> dict[str, bt.Robot]:
    """The arms by catalog name (the Panda's catalog entry locks its fingers)."""
    return {name: bt.load_robot(name) for name in ROBOTS}


# ----------------------------------------------------------------------------------------------
# The torque guarantee


def _box(robot: bt.Robot) -> tuple[np.ndarray, np.ndarray]:
    """Where q is drawn: the joint limits, +-2 pi where a joint has none [rad or m]."""
    lo = np.where(np.isfinite(robot.lower), robot.lower, -2 * np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, 2 * np.pi)
    return lo, hi


def _huge(rng: np.random.Generator, shape: tuple[int, ...], top: float) -> np.ndarray:
    """Signed magnitudes log-uniform in [1e-6, 10^top]; some 0, +-inf or +-the largest float."""
    x = np.sign(rng.uniform(-1, 1, shape)) * 10.0 ** rng.uniform(-6.0, top, shape)
    special = np.array([0.0, np.inf, -np.inf, np.finfo(float).max, -np.finfo(float).max])
    mask = rng.uniform(size=shape) < 0.02
    x[mask] = rng.choice(special, size=int(mask.sum()))
    return x


@st.composite
def _batches(draw: st.DrawFn, robot: bt.Robot, controller: str) -> dict[str, object]:
    """One batch: gains, and the seed and error magnitudes the states are drawn from."""
    n = robot.nv
    positive = st.floats(-2.0, 3.0).map(lambda k: 10.0**k)  # 0.01 .. 1000 [N.m]
    gains = {
        "kp": draw(st.lists(positive, min_size=n, max_size=n)),
        "kd": draw(st.lists(positive, min_size=n, max_size=n)),
    }
    if not bt.CONTROLLERS[controller].fixed_error_gain:
        sigma = st.floats(1.0, 100.0)
        gains["ke"] = draw(st.lists(sigma, min_size=n, max_size=n))
        gains["kxi"] = draw(st.lists(sigma, min_size=n, max_size=n))
    return {
        "seed": draw(st.integers(0, 2**63 - 1)),
        "e_top": draw(st.floats(0.0, 300.0)),  # errors up to 10^e_top [rad]
        "xi_top": draw(st.floats(0.0, 300.0)),  # filter outputs up to 10^xi_top [rad/s]
        "gains": gains,
    }


def _states(robot: bt.Robot, batch: dict[str, object]) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(batch["seed"])  # type: ignore[arg-type]
    n = robot.nv
    lo, hi = _box(robot)
    vmax = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, 10.0)
    return {
        "q": rng.uniform(lo, hi, (BATCH, n)),
        "qd_dot": rng.uniform(-3 * vmax, 3 * vmax, (BATCH, n)),  # [rad/s]
        "qd_ddot": rng.uniform(-100.0, 100.0, (BATCH, n)),  # [rad/s^2]
        "e": _huge(rng, (BATCH, n), float(batch["e_top"])),  # type: ignore[arg-type]
        "xi": _huge(rng, (BATCH, n), float(batch["xi_top"])),  # type: ignore[arg-type]
    }


def _feedforward_many(robot: bt.Robot, s: dict[str, np.ndarray]) -> np.ndarray:
    return np.array(
        [
            feedforward(robot, robot.configuration(q), a, b)
            for q, a, b in zip(s["q"], s["qd_dot"], s["qd_ddot"])
        ]
    )


def _torques(ctrl: TrackingController, s: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(tau, feedforward) of Eq. (14) for a batch of states, and a spot check against torque()."""
    robot = ctrl.robot
    ff = _feedforward_many(robot, s)
    with np.errstate(over="ignore"):  # sigma * 1e300 overflows to inf; sat(inf) = p
        tau = ff + ctrl.feedback(s["e"], s["xi"])
        size = len(s["q"])
        for i in range(0, size, size // 4):
            one = ctrl.torque(
                robot.configuration(s["q"][i]),
                s["e"][i],
                s["xi"][i],
                s["qd_dot"][i],
                s["qd_ddot"][i],
            )
            np.testing.assert_allclose(one, tau[i], rtol=1e-13, atol=1e-12)
    return tau, ff


def _count(record: list[int], tried: list[int], bad: np.ndarray, describe) -> None:
    """Add a batch to the tally (states, violations); raise on the first violation."""
    record[0] += bad.shape[0]
    record[1] += int(bad.sum())
    tried[0] += bad.shape[0]
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise AssertionError(describe(i, j))


def _settings(examples: int, *health: HealthCheck):
    return settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, *health],
        database=None,
    )


def _run_strict_bound(
    robot: bt.Robot,
    controller: str,
    states: int,
    tally: dict,
    make: Callable[[str, bt.Robot, bt.Gains], TrackingController] = bt.make_controller,
) -> None:
    """Hypothesis batches until ``states`` states are tried; ``make`` builds the controller."""
    key = (robot.name, controller, "strict bound, Eq. (15)")
    record = tally.setdefault(key, [0, 0])
    tried = [0]

    @_settings(math.ceil(states / BATCH), HealthCheck.data_too_large)
    @given(batch=_batches(robot, controller))
    def check(batch):
        gains = bt.Gains.for_robot(robot, **batch["gains"])
        ctrl = make(controller, robot, gains)
        s = _states(robot, batch)
        tau, ff = _torques(ctrl, s)
        bound = np.abs(ff) + ctrl.feedback_bound
        bad = ~(np.abs(tau) <= bound * (1.0 + ROUNDING))  # NaN counts as a violation
        _count(
            record,
            tried,
            bad,
            lambda i, j: (
                f"{robot.name}/{controller} joint {robot.joint_names[j]}: |tau| = "
                f"{abs(tau[i, j])} > bound {bound[i, j]} at e = {s['e'][i, j]}, "
                f"xi = {s['xi'][i, j]}"
            ),
        )

    check()
    assert tried[0] >= states, f"Hypothesis ran {tried[0]} states, fewer than {states}"


@pytest.mark.parametrize("controller", BOUNDED)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_strict_bound_fast(robots, torque_tally, robot_name, controller):
    _run_strict_bound(robots[robot_name], controller, FAST_STATES, torque_tally)


@pytest.mark.slow
@pytest.mark.parametrize("controller", BOUNDED)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_strict_bound_slow(robots, torque_tally, robot_name, controller):
    _run_strict_bound(robots[robot_name], controller, SLOW_STATES, torque_tally)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # inf - inf in the leak
def test_the_check_catches_a_leaky_saturation(robots):
    """A saturation that leaks (atan(x) + 1e-9 x) while claiming p = pi/2 is caught at once."""
    leaky = bt.Saturation(
        "leaky", lambda x, s: np.arctan(s * x) + 1e-9 * x, lambda x, s: s, np.pi / 2
    )

    def make(name, robot, gains):
        return TrackingController(robot, gains, leaky, name)

    with pytest.raises(AssertionError, match="> bound"):
        _run_strict_bound(robots["direct_drive_2dof"], "liu_zhu", BATCH, {}, make)


# Certified gains never exceed tau_M


@st.composite
def _certified_settings(draw: st.DrawFn, robot: bt.Robot, controller: str) -> dict[str, object]:
    """A trajectory inside the arm's position and velocity limits, and gains designed and
    certified for it (boundtrack.analysis.certificate.design_gains, then certify)."""
    from hypothesis import assume

    from boundtrack.analysis.certificate import certify, design_gains, feedforward_bound
    from boundtrack.control.trajectories import Sinusoid, check_limits

    n = robot.nv
    unit = st.floats(0.0, 1.0)
    frac = np.array(draw(st.lists(unit, min_size=3 * n, max_size=3 * n))).reshape(3, n)
    lo, hi = robot.lower, robot.upper
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(finite, 0.5 * (lo + hi), 0.0)
    half = np.where(finite, 0.5 * (hi - lo), np.pi)
    amp = np.minimum(0.05 + 0.45 * frac[0], 1.0) * 0.8 * half  # [rad], inside the range
    center = mid + (frac[1] - 0.5) * 2.0 * (0.9 * half - amp)
    vmax = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, 10.0)
    omega = (0.1 + 0.8 * frac[2]) * vmax / np.maximum(amp, 1e-9)  # [rad/s]: |q̇d| < 0.9 vmax
    omega = np.minimum(omega, 6.0)
    trajectory = Sinusoid(center=center, amplitude=amp, omega=omega, phase=0.0)
    duration = 4.0  # [s]
    check_limits(robot, trajectory, duration)
    positive = st.floats(-1.0, 2.0).map(lambda k: 10.0**k)
    gains = {
        "kp": draw(st.lists(positive, min_size=n, max_size=n)),
        "kd": draw(st.lists(positive, min_size=n, max_size=n)),
    }
    if not bt.CONTROLLERS[controller].fixed_error_gain:
        gains["ke"] = draw(st.lists(st.floats(1.0, 20.0), min_size=n, max_size=n))
        gains["kxi"] = draw(st.lists(st.floats(1.0, 20.0), min_size=n, max_size=n))
    # slow the trajectory down until its feedforward leaves room below tau_M, then draw a margin
    # that still leaves some (design_gains would otherwise have nothing to design)
    for _ in range(8):
        ff, _, _ = feedforward_bound(robot, trajectory, duration)
        if np.all(ff < 0.95 * robot.effort_limit):
            break
        trajectory = Sinusoid(center=center, amplitude=amp, omega=0.5 * trajectory.omega)
    room = float(np.min(1.0 - ff / robot.effort_limit))
    assume(room > 0.01)  # gravity alone takes (nearly) all of some joint's torque
    margin = draw(st.floats(0.0, 0.9)) * room
    base = bt.make_controller(controller, robot, bt.Gains.for_robot(robot, **gains))
    designed = design_gains(base, trajectory, duration, margin=margin)
    ctrl = bt.make_controller(controller, robot, designed)
    cert = certify(ctrl, trajectory, duration, margin=margin)
    assert cert.certified, cert.table()
    return {
        "controller": ctrl,
        "trajectory": trajectory,
        "duration": duration,
        "bound": np.array([j.bound for j in cert.joints]),
        "seed": draw(st.integers(0, 2**63 - 1)),
        "e_top": draw(st.floats(0.0, 300.0)),
        "xi_top": draw(st.floats(0.0, 300.0)),
    }


def _run_certified(robot: bt.Robot, controller: str, states: int, tally: dict) -> None:
    key = (robot.name, controller, "tau_M, certified gains")
    record = tally.setdefault(key, [0, 0])
    tried = [0]
    batch = CERTIFIED_BATCH

    @_settings(math.ceil(states / batch), HealthCheck.filter_too_much)
    @given(setting=_certified_settings(robot, controller))
    def check(setting):
        ctrl = setting["controller"]
        rng = np.random.default_rng(setting["seed"])
        n = robot.nv
        t = rng.uniform(0.0, setting["duration"], batch)
        _, qd_dot, qd_ddot = setting["trajectory"].evaluate_many(t)
        s = {
            # any configuration: the certificate holds for all q, inside the limits or not
            "q": rng.uniform(-2 * np.pi, 2 * np.pi, (batch, n)),
            "qd_dot": qd_dot,
            "qd_ddot": qd_ddot,
            "e": _huge(rng, (batch, n), setting["e_top"]),
            "xi": _huge(rng, (batch, n), setting["xi_top"]),
        }
        if robot.has_continuous or robot.model.nq != n:
            s["q"] = np.clip(s["q"], *_box(robot))
        tau, _ = _torques(ctrl, s)
        over_bound = ~(np.abs(tau) <= setting["bound"] * (1.0 + ROUNDING))
        over_limit = ~(np.abs(tau) < robot.effort_limit)
        _count(
            record,
            tried,
            over_bound | over_limit,
            lambda i, j: (
                f"{robot.name}/{controller} joint {robot.joint_names[j]}: |tau| = "
                f"{abs(tau[i, j])} N.m, certified bound {setting['bound'][j]}, "
                f"tau_M = {robot.effort_limit[j]}"
            ),
        )

    check()
    assert tried[0] >= states, f"Hypothesis ran {tried[0]} states, fewer than {states}"


@pytest.mark.parametrize("controller", BOUNDED)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_certified_gains_stay_below_tau_max_fast(robots, torque_tally, robot_name, controller):
    _run_certified(robots[robot_name], controller, 2 * CERTIFIED_BATCH, torque_tally)


@pytest.mark.slow
@pytest.mark.parametrize("controller", BOUNDED)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_certified_gains_stay_below_tau_max_slow(robots, torque_tally, robot_name, controller):
    _run_certified(robots[robot_name], controller, SLOW_STATES, torque_tally)


def test_uncertified_gains_do_exceed_tau_max(robots, paper_gains):
    """The check above can fail: the paper's gains x10 are not certified, and a state with large
    errors drives joint 2 past tau_2M = 20 N.m."""
    from boundtrack.analysis.certificate import certify

    robot = robots["direct_drive_2dof"]
    ctrl = bt.make_controller("liu_zhu", robot, paper_gains.scaled(kp=10, kd=10))
    cert = certify(ctrl, bt.paper_trajectory(), 10.0)
    assert not cert.certified and "joint2" in cert.failing
    q, qd, qdd = np.array([0.5, 0.5]), np.zeros(2), np.zeros(2)
    tau = ctrl.torque(q, np.full(2, 1e6), np.full(2, 1e6), qd, qdd)
    assert abs(tau[1]) > robot.effort_limit[1]


def test_unbounded_controller_is_not_covered(robots):
    """loria_ortega (linear) has p = inf: its 'bound' is infinite, so it is left out on purpose."""
    ctrl = bt.make_controller(
        "loria_ortega",
        robots["direct_drive_2dof"],
        bt.Gains.for_robot(robots["direct_drive_2dof"], kp=1.0, kd=1.0),
    )
    assert np.all(np.isinf(ctrl.feedback_bound))
    assert set(BOUNDED) == {n for n, s in bt.CONTROLLERS.items()
                            if s.saturation != "linear" and s.controller_class is None}


# ----------------------------------------------------------------------------------------------
# Dynamics identities


def _unit_states(n: int) -> st.SearchStrategy:
    unit = st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n).map(np.array)
    sym = st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n).map(np.array)
    return st.tuples(unit, sym, sym)


def _state(robot: bt.Robot, draw: tuple[np.ndarray, np.ndarray, np.ndarray]):
    lo, hi = _box(robot)
    theta = lo + draw[0] * (hi - lo)
    return robot.configuration(theta), 5.0 * draw[1], 50.0 * draw[2]  # [rad], [rad/s], [rad/s^2]


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_dynamics_identities(robots, robot_name):
    robot = robots[robot_name]
    model, data = robot.model, robot.data

    @settings(max_examples=60, deadline=None, database=None)
    @given(_unit_states(robot.nv))
    def check(draw):
        q, v, a = _state(robot, draw)
        raw = np.array(pin.crba(model, data, q))
        M = mass_matrix(robot, q)
        scale = float(np.max(np.abs(M)))
        np.testing.assert_allclose(raw, raw.T, rtol=0, atol=1e-12 * scale)  # symmetric as given
        assert np.linalg.eigvalsh(M)[0] > 0.0  # positive definite
        # Mdot - 2C skew-symmetric (Eq. (2)); Mdot along v by central differences
        h = 1e-6
        Mdot = (
            mass_matrix(robot, pin.integrate(model, q, h * v))
            - mass_matrix(robot, pin.integrate(model, q, -h * v))
        ) / (2 * h)
        N = Mdot - 2.0 * coriolis_matrix(robot, q, v)
        tol = 1e-7 * max(1.0, scale * float(np.max(np.abs(v))))
        np.testing.assert_allclose(N + N.T, 0.0, atol=tol)
        # RNEA = M a + C v + G
        rnea = pin.rnea(model, data, q, v, a)
        rhs = M @ a + coriolis_matrix(robot, q, v) @ v + gravity(robot, q)
        np.testing.assert_allclose(rnea, rhs, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(rhs).max()))

    check()


# ----------------------------------------------------------------------------------------------
# The passive arm conserves energy


class _Passive(TrackingController):
    """tau = 0: the arm swings freely under gravity (the filter state is carried along unused)."""

    def feedback(self, e, xi):
        return np.zeros(np.shape(e))

    def torque(self, q, e, xi, qd_dot, qd_ddot):
        return np.zeros(self.robot.nv)


def _energy_drift(robot: bt.Robot, q0: np.ndarray, v0: np.ndarray, duration: float):
    """(max |E(t) - E(0)| [J], max kinetic energy [J]) of the passive arm from (q0, v0)."""
    n = robot.nv
    ctrl = _Passive(robot, bt.Gains.for_robot(robot, kp=1.0, kd=1.0))
    zero = np.zeros(n)
    still = bt.RampedSinusoid(offset=zero, ramp=zero, amplitude=zero, omega=zero, rate=np.ones(n))
    run = bt.simulate(ctrl, still, duration, q0=q0, v0=v0, rate=200.0)  # default LSODA tolerances
    model, data = robot.model, robot.data
    kinetic, total = [], []
    for theta, v in zip(run.q, run.v):
        q = robot.configuration(theta)
        k = pin.computeKineticEnergy(model, data, q, v)
        kinetic.append(k)
        total.append(k + pin.computePotentialEnergy(model, data, q))
    total_arr = np.array(total)
    return float(np.max(np.abs(total_arr - total_arr[0]))), float(np.max(kinetic))


def _passive_check(robot: bt.Robot, examples: int, duration: float) -> None:
    lo, hi = _box(robot)

    @settings(max_examples=examples, deadline=None, database=None)
    @given(_unit_states(robot.nv))
    def check(draw):
        q0 = lo + draw[0] * (hi - lo)
        v0 = 2.0 * draw[1]  # [rad/s]
        drift, kmax = _energy_drift(robot, q0, v0, duration)
        assert drift <= ENERGY_RTOL * max(kmax, 1e-3), (drift, kmax)

    check()


def test_passive_2dof_conserves_energy():
    robot = bt.load_robot("direct_drive_2dof", friction=0.0)
    _passive_check(robot, examples=4, duration=3.0)


@pytest.mark.slow
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_passive_arm_conserves_energy_slow(robot_name):
    robot = bt.load_robot(robot_name, friction=0.0)
    _passive_check(robot, examples=8, duration=5.0)


def test_energy_check_sees_friction():
    """With the URDF's friction F_v = diag{2.5, 0.2} N.m.s/rad the same check fails: energy is
    lost far beyond the tolerance, so the test above can tell."""
    robot = bt.load_robot("direct_drive_2dof")
    drift, kmax = _energy_drift(robot, np.array([1.0, 0.5]), np.array([1.0, -1.0]), 3.0)
    assert drift > 1e3 * ENERGY_RTOL * kmax


def test_the_arms_under_test(robots):
    """The Panda is tested as a 7-DOF arm, its two finger joints locked."""
    assert robots["panda"].nv == 7 and len(robots["panda"].locked_joints) == 2
    assert robots["ur5"].nv == 6 and robots["direct_drive_2dof"].nv == 2
