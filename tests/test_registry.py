"""Every registry has one shape: get (unknown names listed, the closest suggested) and register."""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.control.law import CONTROLLERS, ControllerSpec, get_controller_spec
from boundtrack.control.saturation import SATURATIONS
from boundtrack.control.trajectories import TRAJECTORIES, TrajectoryFamily, make_trajectory
from boundtrack.errors import InputError, UnknownNameError
from boundtrack.model.catalog import ARMS, ArmEntry, resolve
from boundtrack.registry import Registry
from boundtrack.sim.continuous import METHODS
from boundtrack.sim.modes import SIMULATORS


def _new_saturation(name: str) -> bt.Saturation:
    # x / sqrt(1 + x^2) (algebraic sigmoid, p = 1)
    return bt.Saturation(
        name,
        lambda x, s: s * x / np.sqrt(1 + (s * x) ** 2),
        lambda x, s: s / (1 + (s * x) ** 2) ** 1.5,
        1.0,
    )


def _new_family(name: str) -> TrajectoryFamily:
    return TrajectoryFamily(lambda center: bt.Sinusoid(center, 0.0, 1.0), ("center",))


# registry, a known name, a typo of it, a spec that may be added under a new name
REGISTRIES = {
    "controllers": (CONTROLLERS, "liu_zhu", "liu_zu",
                    lambda n: ControllerSpec(n, "tanh", False, "Eq. (14)", "tanh PD+")),
    "saturations": (SATURATIONS, "tanh", "tahn", _new_saturation),
    "trajectories": (TRAJECTORIES, "minimum_jerk", "minimum_jrek", _new_family),
    "arms": (ARMS, "panda", "pandaa",
             lambda n: ArmEntry(n, "the 2-DOF arm again", "boundtrack", "direct_drive_2dof")),
    "integrators": (METHODS, "Radau", "radua", lambda n: METHODS["RK45"]),
    "simulators": (SIMULATORS, "sampled", "sampeld", lambda n: SIMULATORS["continuous"]),
}


@pytest.fixture(params=sorted(REGISTRIES))
def registry(request):
    return REGISTRIES[request.param]


def test_get_of_a_known_name_is_the_mapping_entry(registry) -> None:
    reg, known, _, _ = registry
    assert isinstance(reg, Registry)
    assert known in reg and known in reg.names() and known in list(reg)
    assert reg.get(known) is reg[known] is dict(reg.items())[known]
    assert len(reg) == len(reg.names()) == len(set(reg.names()))


def test_unknown_name_lists_the_known_ones_and_suggests_the_closest(registry) -> None:
    reg, known, typo, _ = registry
    with pytest.raises(UnknownNameError) as err:
        reg.get(typo)
    msg = str(err.value)
    assert f"unknown {reg.kind} {typo!r}; did you mean {known!r}? known: " in msg
    assert all(n in msg for n in reg.names())
    assert err.value.suggestion == known and err.value.known == sorted(reg.names())
    with pytest.raises(KeyError):  # existing `except KeyError` callers keep working
        reg[typo]
    assert reg.get(typo, None) is None  # a default: mapping behaviour, no error


def test_a_name_far_from_every_known_one_gets_no_suggestion(registry) -> None:
    reg, _, _, _ = registry
    with pytest.raises(UnknownNameError) as err:
        reg.get("qqqqqqqqqq")
    assert "did you mean" not in str(err.value) and err.value.suggestion is None


def test_register_refuses_an_existing_name_unless_replace(registry) -> None:
    reg, known, _, make = registry
    old = reg[known]
    order = reg.names()
    with pytest.raises(InputError, match=f"{reg.kind} {known!r} is already registered; pass "
                                         "replace=True"):
        reg.register(known, old)
    assert reg[known] is old
    assert reg.register(known, old, replace=True) is old
    assert reg.names() == order  # replacing keeps the place
    spec = make("zz_new_entry")
    try:
        assert reg.register("zz_new_entry", spec) is spec
        assert reg.get("zz_new_entry") is spec and reg.names()[-1] == "zz_new_entry"
        with pytest.raises(InputError, match="already registered"):
            reg.register("zz_new_entry", spec)
    finally:
        assert reg.unregister("zz_new_entry") is spec
    assert "zz_new_entry" not in reg and reg.names() == order


def test_register_checks_the_spec() -> None:
    with pytest.raises(InputError, match="register a ControllerSpec whose name is 'other'"):
        CONTROLLERS.register("other", CONTROLLERS["msc"])
    bad_sat = ControllerSpec("bad_sat", "sigmoid", False, "", "")
    with pytest.raises(UnknownNameError, match="unknown saturation 'sigmoid'"):
        CONTROLLERS.register("bad_sat", bad_sat)
    with pytest.raises(InputError, match="its bound p = 0.0 must be > 0"):
        bt.register_saturation(bt.Saturation("flat", np.multiply, np.multiply, 0.0))
    with pytest.raises(InputError, match="must be a Python identifier"):
        bt.register_saturation(bt.Saturation("two words", np.multiply, np.multiply, 1.0))
    with pytest.raises(InputError, match="register a TrajectoryFamily"):
        TRAJECTORIES.register("loose", bt.paper_trajectory)  # type: ignore[arg-type]
    for reg in (CONTROLLERS, SATURATIONS, TRAJECTORIES, ARMS):
        assert "bad_sat" not in reg and "flat" not in reg and "loose" not in reg


def test_a_generic_registry() -> None:
    reg: Registry[int] = Registry("colour", [("red", 1), ("green", 2)], hint="Paint one.")
    assert reg.names() == ["red", "green"] and dict(reg) == {"red": 1, "green": 2}
    assert [] not in reg  # an unhashable name is simply not there
    with pytest.raises(UnknownNameError) as err:
        reg.get("gren")
    assert str(err.value) == "unknown colour 'gren'; did you mean 'green'? known: green, red. " \
                             "Paint one."
    assert reg.pop("blue", 0) == 0 and reg.pop("red") == 1 and reg.names() == ["green"]
    with pytest.raises(UnknownNameError, match="unknown colour 'red'; known: green"):
        reg.unregister("red")
    with pytest.raises(InputError, match="non-empty string"):
        reg.register("", 3)


# -- the public functions over the registries ----------------------------------------------------


def test_public_lookups_suggest_the_closest_name(arm2: bt.Robot) -> None:
    with pytest.raises(UnknownNameError, match="did you mean 'atan'"):
        bt.get_saturation("atn")
    with pytest.raises(UnknownNameError, match="did you mean 'moreno_valenzuela'"):
        get_controller_spec("moreno_valenzula")
    gains = bt.Gains.for_robot(arm2, kp=1.0, kd=1.0)
    with pytest.raises(UnknownNameError, match="did you mean 'loria_ortega'"):
        bt.make_controller("loria_ortga", arm2, gains)
    with pytest.raises(UnknownNameError, match="did you mean 'ramped_sinusoid'"):
        make_trajectory("ramped_sinusiod", amplitude=0.1, omega=1.0)
    with pytest.raises(UnknownNameError, match="unknown robot 'ur55'; did you mean 'ur5'"):
        bt.model.catalog.arm_info("ur55")
    ctrl = bt.make_controller("liu_zhu", arm2, gains)
    with pytest.raises(UnknownNameError, match="unknown integrator 'lsoda'; did you mean 'LSODA'"):
        bt.simulate(ctrl, bt.paper_trajectory(), 0.01, method="lsoda")


def test_registered_entries_are_used_by_name(arm2: bt.Robot) -> None:
    gains = bt.Gains.for_robot(arm2, kp=2.0, kd=1.0, ke=2.0, kxi=1.5)
    bt.register_saturation(_new_saturation("alg_reg"))
    CONTROLLERS.register("alg_pd", ControllerSpec("alg_pd", "alg_reg", False, "Eq. (14)", ""))
    TRAJECTORIES.register("hold", _new_family("hold"))
    ARMS.register("arm2_again", ArmEntry("arm2_again", "", "boundtrack", "direct_drive_2dof"))
    try:
        ctrl = bt.make_controller("alg_pd", arm2, gains)
        assert ctrl.saturation is SATURATIONS["alg_reg"]
        e, xi = np.array([0.5, -2.0]), np.array([1.0, 0.0])
        # K_p s e / sqrt(1 + (s e)^2) + K_d s xi / sqrt(1 + (s xi)^2), by hand
        want = 2.0 * np.array([1.0, -4.0]) / np.sqrt([2.0, 17.0]) + [1.5 / np.sqrt(3.25), 0.0]
        np.testing.assert_allclose(ctrl.feedback(e, xi), want, rtol=1e-12)
        tr = make_trajectory("hold", center=[0.3, -0.2])
        np.testing.assert_array_equal(tr.evaluate(7.0)[0], [0.3, -0.2])
        robot = resolve("arm2_again")
        assert robot.name == "arm2_again" and robot.joint_names == arm2.joint_names
    finally:
        CONTROLLERS.unregister("alg_pd")
        SATURATIONS.unregister("alg_reg")
        TRAJECTORIES.unregister("hold")
        ARMS.unregister("arm2_again")
