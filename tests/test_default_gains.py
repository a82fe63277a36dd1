"""Default gains from the effective inertia keep the sampled loop stable; non-convergence warns.

A 12-link planar chain (all axes parallel) was chaotic under the former rule (gains on M_ii at
the home posture): a 1e-9 rad perturbation grew to 0.1 rad in 0.7 s at 1 kHz. The rule is
checked by its own inequalities, by the Schur-complement identity of the effective inertia on
the paper's arm, and by the chain's sensitivity to a perturbation.
"""

from __future__ import annotations

import numpy as np
import pytest

import boundtrack as bt
from boundtrack.analysis.metrics import unconverged
from boundtrack.experiment.config import DEFAULT_STEP_ANGLE, default_experiment, effective_inertia
from boundtrack.sim.run import Run


def planar_chain(n: int = 12, length: float = 1.2, mass: float = 6.0) -> str:
    """URDF text of an n-link planar chain of uniform rods about parallel y axes [m, kg]."""
    L, m, r = length / n, mass / n, 0.02
    ixx = m * (3 * r**2 + L**2) / 12
    out = ['<robot name="planar_chain">', '<link name="base"/>']
    parent = "base"
    for i in range(n):
        out += [
            f'<joint name="j{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i + 1}"/><origin xyz="0 0 {0.0 if i == 0 else L}"/>'
            f'<axis xyz="0 1 0"/><limit lower="-3.14" upper="3.14" effort="{120.0 - 9.0 * i}" '
            'velocity="5"/><dynamics damping="0.05"/></joint>',
            f'<link name="l{i + 1}"><inertial><origin xyz="0 0 {L / 2}"/><mass value="{m}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{ixx}" iyz="0" izz="{0.5 * m * r * r}"/>'
            '</inertial></link>',
        ]
        parent = f"l{i + 1}"
    return "\n".join([*out, "</robot>"])


@pytest.fixture(scope="module")
def chain(tmp_path_factory) -> bt.Robot:
    path = tmp_path_factory.mktemp("chain") / "planar12.urdf"
    path.write_text(planar_chain())
    return bt.load_urdf(path)


def test_effective_inertia_is_the_schur_complement_on_the_paper_arm(arm2) -> None:
    """1 / (M^-1)_11 = M11 - M12^2 / M22 with the printed M (closed form, q2 = const)."""
    tr = bt.Sinusoid(center=[0.0, 1.1], amplitude=[0.3, 0.0], omega=[1.0, 1.0])
    c = np.cos(1.1)
    m11, m12, m22 = 3.3 + 0.24 * c, 0.11 + 0.12 * c, 0.11
    m = effective_inertia(arm2, tr, 1.0)
    # the default posture (q = 0, cos = 1) is also visited: the minimum of both
    c0 = 1.0
    first = min(m11 - m12**2 / m22, (3.3 + 0.24 * c0) - (0.11 + 0.12 * c0) ** 2 / m22)
    assert m[0] == pytest.approx(first, rel=1e-9)
    second = min(m22 - m12**2 / m11, m22 - (0.11 + 0.12 * c0) ** 2 / (3.3 + 0.24 * c0))
    assert m[1] == pytest.approx(second, rel=1e-9)


def test_the_chain_gains_obey_the_sampled_loop_margin(chain) -> None:
    ex = default_experiment(chain, duration=2.0)
    g = ex.gains
    m = effective_inertia(chain, ex.trajectory, ex.duration)
    assert np.all(g.kp + g.kd * g.u <= m * (DEFAULT_STEP_ANGLE * ex.rate) ** 2 * (1 + 1e-12))
    assert np.min(m / np.diag(bt.model.dynamics.mass_matrix(
        chain, chain.configuration(chain.default_posture())))) < 0.1  # far below M_ii


def test_the_chain_is_not_chaotic_at_1_khz(chain) -> None:
    """A 1e-9 rad change of q(0) stays a ~1e-9 change: the loop is not sensitive to it."""
    ex = default_experiment(chain, duration=2.0)
    q0, v0 = ex.initial_state()
    a = bt.simulate_sampled(ex.controller(), ex.trajectory, 2.0, q0=q0, v0=v0)
    b = bt.simulate_sampled(ex.controller(), ex.trajectory, 2.0, q0=q0 + 1e-9, v0=v0)
    assert np.max(np.abs(a.q - b.q)) < 1e-7  # the former rule: 6.6e-6 at 2 s, growing


def _synthetic(e: np.ndarray) -> Run:
    t = np.linspace(0.0, 10.0, e.shape[0])
    z = np.zeros_like(e)
    return Run(t=t, q=z, v=z, q_des=z, qd_des=z, e=e, xi=z, tau=z,
               metadata={"joint_names": ["a", "b"], "joint_units": ["rad", "m"]})


def test_unconverged_names_the_joint_that_neither_settles_nor_shrinks() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    settles = 0.1 * np.exp(-3.0 * t)  # into its band
    stuck = 0.1 * (0.5 + 0.5 * np.exp(-t))  # ends at half of e(0): not converged
    lines = unconverged(_synthetic(np.column_stack([settles, stuck])))
    assert len(lines) == 1 and "'b'" in lines[0] and " m " in lines[0]
    slow = 0.1 * np.exp(-0.5 * t)  # never in the band, but shrank more than tenfold
    assert unconverged(_synthetic(np.column_stack([slow, settles]))) == []
