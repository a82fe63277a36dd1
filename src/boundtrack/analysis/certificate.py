"""The a-priori torque certificate (Eqs. (15)-(16)), gain design, and Proposition 1's estimate.

By Eq. (14) and property iii), whatever e and xi are, each joint's torque obeys

    |tau_i| <= |M_i(q) q̈d + C_i(q, q̇d) q̇d + G_i(q) + f_vi q̇di| + (k_pi + k_di) p.      (15)

:func:`certify` bounds the feedforward part from above over **every configuration q** and every
t in [0, T], so the bound holds on the whole run, from any initial error, whatever the arm does.

Method (an analytic bound; guaranteed):

1. *Configuration maxima, analytic.* For a kinematic tree of revolute and prismatic joints,
   each term is a sum over the bodies b moved by a joint. With rho_kb >= |p_b - o_k| (COM of b to
   the origin of joint k: the sum of the joint offsets along the chain plus b's COM lever, plus
   the stroke of prismatic joints on the way), the triangle inequality gives, for all q,

   - |M_ij(q)| <= Mbar_ij = sum_b m_b J_bi J_bj + lambda_max(I_b) (J_bi = rho_ib for revolute i,
     1 for prismatic; the rotational term for revolute pairs only), plus the armature on i = j;
   - |G_i(q)| <= Gbar_i = |g| s_i sum_b m_b J_bi, s_i = |g x a_i| / |g| when a_i's direction in
     the world is fixed by the structure (every revolute ancestor parallel to it), else 1;
   - |dM_ij/dq_k| <= D_ijk from how joint k moves the points, axes and inertias below it
     (zero when k is an ancestor of i and j, which turn together), and the Christoffel symbols
     Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2 obey |Gamma_ijk| <= Gbar_ijk =
     (D_ijk + D_ikj + D_jki) / 2 (D_iik / 2 when j = i or k = i, where two terms cancel).
     Since (C(q, v) v)_i = v^T Gamma_i(q) v, |C_i(q, v) v| <= |v|^T Gbar_i |v| <= k_ci ||v||^2
     with k_ci = ||Gbar_i||_2 >= max_q ||Gamma_i(q)||_2.

   These hold for every angle of the revolute joints (not only inside the limits), so they cover
   any configuration reached; a prismatic joint enters through its stroke, max(|lower|, |upper|).
2. *Time maxima, guaranteed.* The trajectory is sampled on a grid of spacing h (<= 1 ms), and
   each maximum is raised by h/2 times a bound of its time derivative built from the trajectory's
   analytic jerk bound (:meth:`~boundtrack.control.trajectories.Trajectory.bounds`).
3. *The certified bound* of joint i is B_i = max_t [sum_j Mbar_ij |q̈dj| + |q̇d|^T Gbar_i |q̇d|
   + f_vi |q̇di|] + Gbar_i + (k_pi + k_di) p, an upper bound of the right-hand side of Eq. (15).
   The printed right-hand side of Eq. (16), ||M_i|| ||q̈d|| + ||C_di|| ||q̇d|| + |G_i| + f_vi |q̇di|
   + (k_pi + k_di) p with ||M_i||max <= ||Mbar_i||, ||C_di||max <= k_ci ||q̇d||max, is reported
   too; it is never smaller than B_i (it maximizes each term separately).
   Joint i is certified when B_i <= (1 - margin) tau_iM, and strictly below tau_iM.

For the paper's own setting Eq. (16) with exact maxima gives 123.8 N.m > tau_1M = 120 N.m on
joint 1 (3.547 x 15.11 + 0.194 x 5.03^2 + 49.98 + 2.5 x 2.37 + 6 x pi/2), so the printed
inequality does not hold there; the bound B_1 of the same Eq. (15), maximized jointly over time,
is about 108 N.m and certifies it.

Within the joint limits (``within_limits=True``; CLI ``--within-limits``; TOML ``[certify]
within_limits = true``): a real controller keeps q inside the position limits, and gravity, the
term that depends most on q, is then bounded over that box only
(:func:`~boundtrack.analysis.gravity_box.gravity_bound_in_box`: guaranteed, by branch and bound,
and never above the all-configuration bound). M and the Christoffel symbols keep their
all-configuration bounds, which hold in the box too. Such a certificate covers only runs whose q
stays inside the limits; :attr:`Certificate.region` names the region certified.

How tight: the largest values found by sampling configurations inside the joint limits plus a
local maximization (:attr:`Certificate.attained`) are lower bounds of the true maxima, reported
beside the analytic bounds.

Proposition 1's condition Eq. (26), k_dm a1/k_xiM + f_vm (a1/k_xiM)^2 - k_c ||q̇d||M (a2/k_xim)^2
> 0, is reported as an *estimate* (:func:`proposition1`): k_c is the largest ||C(q, x)|| / ||x||
found over sampled q and directions x, and a2 depends on the radius eta of the initial states.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .._checks import check_number
from ..control.law import LAW_METHODS, Gains, TrackingController, check_controller
from ..control.saturation import Saturation
from ..control.trajectories import Trajectory, TrajectoryBounds, check_dof, time_grid
from ..errors import CheckFailed, InputError, UnknownNameError
from ..model.dynamics import coriolis_matrix, gravity, mass_matrix, rnea_many
from ..model.robot import Robot
from .chain import Chain, chain, parallel
from .gravity_box import cached_gravity_bound

if TYPE_CHECKING:
    from .tight import TightBound

#: The regions a certificate covers: every configuration, or the box of the position limits.
ALL_REGION = "all configurations"
LIMITS_REGION = "the joint-limit box (q inside the position limits)"

METHOD = (
    "analytic bound, valid for every configuration (chain lengths, masses and inertias by the "
    "triangle inequality) and guaranteed in time (grid maxima plus spacing/2 x an analytic "
    "derivative bound)"
)


# --------------------------------------------------------------------------------------------
# configuration maxima: analytic bounds of M, G and the Christoffel symbols
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModelBounds:
    """Upper bounds over all configurations: |M_ij| <= ``M``, |G_i| <= ``G``, |Gamma_ijk| <=
    ``Gamma`` (SI: kg.m^2, N.m, kg.m^2)."""

    M: np.ndarray
    G: np.ndarray
    Gamma: np.ndarray
    #: Where G is bounded: :data:`ALL_REGION` or :data:`LIMITS_REGION`.
    region: str = ALL_REGION

    @property
    def m_row(self) -> np.ndarray:
        """||M_i||max bounds: Euclidean norm of each row of ``M`` [kg.m^2]."""
        return np.linalg.norm(self.M, axis=1)

    @property
    def k_c(self) -> np.ndarray:
        """k_ci = ||Gbar_i||_2 [kg.m^2]: ||C_i(q, v)|| <= k_ci ||v|| for the Christoffel C."""
        return np.array([np.max(np.abs(np.linalg.eigvalsh(g))) for g in self.Gamma])


def model_bounds(robot: Robot, *, within_limits: bool = False) -> ModelBounds:
    """Analytic upper bounds of |M_ij(q)|, |G_i(q)|, |Gamma_ijk(q)| over all q (module doc).

    ``within_limits``: G is bounded over the joint-limit box instead
    (:func:`~boundtrack.analysis.gravity_box.gravity_bound_in_box`, never above the
    all-configuration bound); M and Gamma keep their all-configuration bounds, which hold there
    too. :attr:`ModelBounds.region` says which region G was bounded over.
    """
    ch = chain(robot)
    Mb = _mass_bound(robot, ch)
    Gb = _gravity_bound(robot, ch)
    D = _mass_derivative_bound(robot, ch)
    Gam = 0.5 * (D + np.transpose(D, (0, 2, 1)) + np.transpose(D, (2, 0, 1)))
    # Gam[i, j, k] = (D_ijk + D_ikj + D_jki) / 2; with j = i (or k = i) two terms cancel exactly:
    # Gamma_iik = Gamma_iki = dM_ii/dq_k / 2
    for i in range(robot.nv):
        Gam[i, i, :] = 0.5 * D[i, i, :]
        Gam[i, :, i] = 0.5 * D[i, i, :]
    if within_limits:
        lo, hi = _box(robot)
        Gb = np.minimum(Gb, cached_gravity_bound(robot, lo, hi, ch).bound)
        return ModelBounds(M=Mb, G=Gb, Gamma=Gam, region=LIMITS_REGION)
    return ModelBounds(M=Mb, G=Gb, Gamma=Gam)


def _jbar(ch: Chain, i: int, b: int) -> float:
    """>= the lever of body ``b`` about joint ``i`` (1 for a prismatic joint) [m]."""
    return ch.R[(i, b)] if ch.revolute[i] else 1.0


def _s_ax(ch: Chain, i: int, k: int) -> float:
    """>= |a_i x a_k| for i an ancestor of k (0 when structurally parallel)."""
    if not (ch.revolute[i] and ch.revolute[k]):
        return 1.0
    d = ch.direction_in(k, i)
    return 0.0 if d is not None and parallel(d, ch.axes[i]) else 1.0


def _mass_bound(robot: Robot, ch: Chain) -> np.ndarray:
    """(n, n) bounds of |M_ij(q)| over all q [kg.m^2, kg.m or kg]."""
    model = robot.model
    rev, idx, anc, sub = ch.revolute, ch.idx, ch.ancestors, ch.subtree
    n = robot.nv
    Mb = np.zeros((n, n))
    for i in range(1, model.njoints):
        for j in range(1, model.njoints):
            if i in anc[j]:
                lo_joint = j
            elif j in anc[i]:
                lo_joint = i
            else:
                continue
            total = 0.0
            for b in sub[lo_joint]:
                total += ch.mass[b] * _jbar(ch, i, b) * _jbar(ch, j, b)
                if rev[i] and rev[j]:
                    total += ch.moments[b, 1]
            Mb[idx[i], idx[j]] = total
    Mb[np.diag_indices(n)] += np.asarray(model.armature, dtype=float)
    return Mb


def _gravity_bound(robot: Robot, ch: Chain) -> np.ndarray:
    """(n,) bounds of |G_i(q)| over all q [N.m or N]."""
    model = robot.model
    gnorm = float(np.linalg.norm(np.asarray(model.gravity.linear, dtype=float)))
    Gb = np.zeros(robot.nv)
    for i in range(1, model.njoints):
        Gb[ch.idx[i]] = gnorm * ch.gravity_factor(i) * sum(
            ch.mass[b] * _jbar(ch, i, b) for b in ch.subtree[i]
        )
    return Gb


def _mass_derivative_bound(robot: Robot, ch: Chain) -> np.ndarray:
    """(n, n, n) bounds D[i, j, k] >= |dM_ij / dq_k| over all q."""
    nj, n = robot.model.njoints, robot.nv
    idx, anc = ch.idx, ch.ancestors
    D = np.zeros((n, n, n))
    for i in range(1, nj):
        for j in range(1, nj):
            if j in anc[i] and j != i:
                continue  # filled by symmetry from (j, i)
            if i not in anc[j]:
                continue  # not on one chain: M_ij = 0
            # here i is an ancestor of j (or i == j)
            for k in range(1, nj):
                if k in anc[i]:
                    continue  # turns or slides i, j and every body below them together
                if j not in anc[k] and k not in anc[j]:
                    continue  # on another branch: moves none of the bodies below j
                total = _dmass_term(ch, i, j, k)
                D[idx[i], idx[j], idx[k]] = total
                D[idx[j], idx[i], idx[k]] = total
    return D


def _dmass_term(ch: Chain, i: int, j: int, k: int) -> float:
    """>= |dM_ij / dq_k| for i an ancestor of j (or i == j) and k on their chain below i."""
    rev, lam, mass = ch.revolute, ch.moments, ch.mass
    total = 0.0
    between = k in ch.ancestors[j]  # i < k <= j on the chain
    bodies = ch.subtree[j] if between else ch.subtree[k]
    for b in bodies:
        ji, jj = _jbar(ch, i, b), _jbar(ch, j, b)
        if rev[k]:
            rk = ch.R[(k, b)]
            if between:
                dui = rk if rev[i] else 0.0
                duj = jj
                total += mass[b] * (dui * jj + ji * duj)
                if rev[i] and rev[j]:
                    total += _s_ax(ch, i, k) * lam[b, 1]
            else:
                dui = rk if rev[i] else 0.0
                duj = rk if rev[j] else 0.0
                total += mass[b] * (dui * jj + ji * duj)
                if rev[i] and rev[j]:
                    total += (lam[b, 1] - lam[b, 0]) * (_s_ax(ch, i, k) + _s_ax(ch, j, k))
        else:
            dui = 1.0 if rev[i] else 0.0
            duj = (1.0 if rev[j] else 0.0) if not between else 0.0
            total += mass[b] * (dui * jj + ji * duj)
    return total


# --------------------------------------------------------------------------------------------
# attained values (lower bounds of the maxima) by sampling + local maximization
# --------------------------------------------------------------------------------------------


def christoffel(robot: Robot, q: np.ndarray, pool: pin.ModelPool | None = None) -> np.ndarray:
    """Gamma_i(q) (n, n, n), symmetric in the last two indices: (C(q, v) v)_i = v^T Gamma_i v.

    By polarization of c(v) = rnea(q, v, 0) - G(q): Gamma_jk = (c(e_j + e_k) - c(e_j - e_k)) / 4
    (exact, no finite differences). ``q`` is Pinocchio's configuration. The 1 + n^2 RNEA calls
    go in one ``rneaInParallel`` call (pass a ``pool`` of the robot's model when calling often).
    """
    n = robot.nv
    v, zero, j, k = _polarization(n)
    qs = np.repeat(np.asarray(q, dtype=float)[None, :], v.shape[0], axis=0)
    pool = pool if pool is not None else pin.ModelPool(robot.model, 1)
    c = rnea_many(robot.model, qs, v, zero, pool)  # row m: rnea(q, v_m, 0)
    out = np.zeros((n, n, n))
    diag = np.arange(n)
    out[:, diag, diag] = (c[1 : n + 1] - c[0]).T
    m = j.size
    half = 0.25 * (c[n + 1 : n + 1 + m] - c[n + 1 + m :])
    out[:, j, k] = half.T
    out[:, k, j] = half.T
    return out


@functools.lru_cache(maxsize=32)
def _polarization(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Velocities 0, e_j, then e_j + e_k and e_j - e_k for j < k (rows), zero accelerations,
    and the (j, k) pairs, for :func:`christoffel` on n joints."""
    eye = np.eye(n)
    j, k = np.triu_indices(n, 1)
    v = np.vstack((np.zeros(n), eye, eye[j] + eye[k], eye[j] - eye[k]))
    for arr in (v, j, k):
        arr.setflags(write=False)
    zero = np.zeros_like(v)
    zero.setflags(write=False)
    return v, zero, j, k


def _box(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    lo = np.where(robot.full_circle | ~np.isfinite(robot.lower), -np.pi, robot.lower)
    hi = np.where(robot.full_circle | ~np.isfinite(robot.upper), np.pi, robot.upper)
    return lo, hi


@dataclass(frozen=True)
class Attained:
    """Largest values found inside the joint limits (lower bounds of the true maxima):
    ||M_i||, |G_i|, ||Gamma_i||_2 per joint, and k_c = max ||C(q, x)|| / ||x|| (Eq. (7))."""

    m_row: np.ndarray
    G: np.ndarray
    k_c_row: np.ndarray
    k_c: float
    samples: int


def attained(robot: Robot, samples: int = 200, seed: int = 0, polish: int = 1) -> Attained:
    """Sample configurations uniformly in the joint limits (a whole turn for full-circle joints),
    then locally maximize each quantity from the best sample (L-BFGS-B, ``polish`` starts)."""
    from scipy.optimize import minimize  # slow to import: only when a search runs

    rng = np.random.default_rng(seed)
    lo, hi = _box(robot)
    n = robot.nv
    cfg = robot.configuration
    pool = pin.ModelPool(robot.model, 1)

    def quantities(theta: np.ndarray) -> np.ndarray:
        q = cfg(theta)
        M = mass_matrix(robot, q)
        G = gravity(robot, q)
        Gam = christoffel(robot, q, pool)
        kc = np.max(np.abs(np.linalg.eigvalsh(Gam)), axis=1)  # all n symmetric Gamma_i at once
        return np.concatenate((np.linalg.norm(M, axis=1), np.abs(G), kc))

    thetas = rng.uniform(lo, hi, size=(samples, n))
    vals = np.array([quantities(th) for th in thetas])
    best = vals.max(axis=0)
    for col in range(3 * n):
        order = np.argsort(vals[:, col])[::-1][:polish]
        for s in order:
            res = minimize(lambda th, c=col: -quantities(th)[c], thetas[s], method="L-BFGS-B",
                           bounds=list(zip(lo, hi)), options={"maxiter": 25})
            best[col] = max(best[col], -float(res.fun))
    # k_c of Property 4: ||C(q, x)||_2 / ||x|| over sampled q and directions
    kc = 0.0
    for th in thetas[: max(20, samples // 5)]:
        q = cfg(th)
        for x in np.vstack((np.eye(n), rng.normal(size=(n, n)))):
            C = coriolis_matrix(robot, q, x)
            kc = max(kc, float(np.linalg.norm(C, 2) / np.linalg.norm(x)))
    return Attained(m_row=best[:n], G=best[n : 2 * n], k_c_row=best[2 * n :], k_c=kc,
                    samples=samples)


# --------------------------------------------------------------------------------------------
# the certificate
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointCertificate:
    """One joint's terms [N.m] (Eq. (16) and the certified bound) against its limit tau_M."""

    joint: str
    tau_max: float
    inertia_term: float
    coriolis_term: float
    gravity_term: float
    friction_term: float
    feedback_term: float
    eq16: float
    feedforward: float
    bound: float
    certified: bool
    eq16_holds: bool
    #: The unit of every term: "N.m" (revolute joint) or "N" (prismatic joint).
    unit: str = "N.m"
    #: The dry friction the law compensates, F_ci tanh(max |q̇di| / v_s) (0 when it does not):
    #: a term of the law's feedforward beyond Eq. (14)'s, so counted in ``eq16`` too.
    coulomb_term: float = 0.0

    @property
    def slack(self) -> float:
        """tau_M - bound [N.m] (negative: not certified)."""
        return self.tau_max - self.bound


def _cell(x: float, width: int, digits: int = 3) -> str:
    """``x`` right-aligned in ``width`` columns: fixed point with ``digits`` decimals, or, where
    that would not fit, three significant digits after a space (wider than ``width`` if need
    be: a URDF's effort limit of 1e300 N.m printed 300 digits)."""
    text = f"{x:>{width}.{digits}f}"
    return text if len(text) < width or len(text) == width and text[0] == " " else (
        f"{' ' + format(x, '.3g'):>{width}}")


@dataclass(frozen=True)
class Certificate:
    """The certificate of one setting: per joint (``joints``, :class:`JointCertificate`) the
    bound of |tau_i| against tau_iM [N.m, N on a prismatic joint], and how it was obtained
    (``method``, ``region``); ``certified`` when every joint is, ``failing`` the joints that
    are not, :meth:`table` the printed report."""

    robot: str
    joints: list[JointCertificate]
    margin: float
    trajectory_bounds: TrajectoryBounds
    model_bounds: ModelBounds
    saturation: str
    p: float
    method: str = METHOD
    attained: Attained | None = None
    time_guaranteed: bool = True
    notes: list[str] = field(default_factory=list)
    #: The configurations the certificate covers: :data:`ALL_REGION` or :data:`LIMITS_REGION`.
    region: str = ALL_REGION
    #: With the tight method: the search, per joint (bound, best attained value and where).
    tight: TightBound | None = None

    def __repr__(self) -> str:
        """One line: robot, verdict, method and region, the joint with the least slack."""
        verdict = ("certified" if self.certified else
                   f"NOT certified ({', '.join(self.failing)})")
        tight = ""
        if self.joints:
            j = min(self.joints, key=lambda x: x.slack / x.tau_max)
            tight = (f", least slack {j.joint}: bound {j.bound:.4g} of {j.tau_max:.4g} "
                     f"{j.unit}")
        method = "tight" if self.tight is not None else "analytic"
        margin = f", margin {self.margin:g}" if self.margin else ""
        return (f"Certificate(robot={self.robot!r}, {verdict}, {method}, {self.region}"
                f"{margin}{tight})")

    @property
    def certified(self) -> bool:
        return all(j.certified for j in self.joints)

    @property
    def failing(self) -> list[str]:
        return [j.joint for j in self.joints if not j.certified]

    def table(self) -> str:
        """The per-joint report, each joint in its unit (N.m, or N for a prismatic joint)."""
        w = max(8, *(len(j.joint) for j in self.joints)) + 2
        dry = any(j.coulomb_term for j in self.joints)  # a column only where the law has it
        head = (f"{'joint':<{w}}{'M q̈d':>9}{'C q̇d':>8}{'G':>9}{'F_v q̇d':>9}"
                + (f"{'F_c':>8}" if dry else "") + f"{'(kp+kd)p':>10}"
                f"{'Eq.(16)':>10}{'bound':>10}{'tau_M':>9}{'unit':>5}{'slack':>10}  status")
        rows = [head]
        for j in self.joints:
            status = "certified" if j.certified else "NOT certified"
            if j.certified and not j.eq16_holds:
                status += " (Eq. (16) as printed does not hold)"
            pct = 100.0 * j.slack / j.tau_max
            rows.append(
                f"{j.joint:<{w}}{_cell(j.inertia_term, 9)}{_cell(j.coriolis_term, 8)}"
                f"{_cell(j.gravity_term, 9)}{_cell(j.friction_term, 9)}"
                + (_cell(j.coulomb_term, 8) if dry else "") + _cell(j.feedback_term, 10)
                + f"{_cell(j.eq16, 10)}{_cell(j.bound, 10)}{j.tau_max:>9.4g}{j.unit:>5}"
                f"{_cell(j.slack, 8, 2)} ({pct:+.1f}%)  {status}"
            )
        return "\n".join(rows)

    def to_dict(self) -> dict[str, object]:
        return {
            "robot": self.robot,
            "certified": self.certified,
            "margin": self.margin,
            "method": self.method,
            "region": self.region,
            "time_guaranteed": self.time_guaranteed,
            "joints": [j.__dict__ | {"slack": j.slack} for j in self.joints],
            "trajectory_bounds": self.trajectory_bounds.to_dict(),
        } | ({"tight": tight_dict(self.tight, self.joint_names)} if self.tight else {})

    @property
    def joint_names(self) -> list[str]:
        return [j.joint for j in self.joints]


def feedforward_bound(
    robot: Robot,
    trajectory: Trajectory,
    duration: float,
    mb: ModelBounds | None = None,
    tb: TrajectoryBounds | None = None,
    spacing: float | None = None,
    *,
    within_limits: bool = False,
    coulomb: bool = False,
) -> tuple[np.ndarray, ModelBounds, TrajectoryBounds]:
    """Per joint, a guaranteed bound of |M_i q̈d + C_i(q, q̇d) q̇d + G_i + f_vi q̇di| over all q (or,
    ``within_limits``, the q inside the position limits) and t in [0, duration] [N.m or N] (step 3
    of the module docstring, without the feedback term). A given ``mb`` sets the region.
    ``coulomb``: the law compensates the arm's dry friction, F_ci tanh(q̇di / v_s), whose size is
    at most F_ci tanh(max |q̇di| / v_s) (tanh increases) and is added."""
    check_dof(trajectory, robot)
    mb = mb or model_bounds(robot, within_limits=within_limits)
    tb = tb or trajectory.bounds(duration, spacing)
    t = time_grid(duration, spacing)
    _, v, a = trajectory.evaluate_many(t)
    av, aa = np.abs(v), np.abs(a)
    fv = robot.friction
    F = aa @ mb.M.T + np.einsum("tj,ijk,tk->ti", av, mb.Gamma, av) + av * fv
    h = float(t[1] - t[0])
    L = mb.M @ tb.jerk + 2.0 * np.einsum("ijk,j,k->i", mb.Gamma, tb.qdd_abs, tb.qd_abs) \
        + fv * tb.qdd_abs
    dry = (robot.coulomb * np.tanh(tb.qd_abs / robot.coulomb_velocity)
           if coulomb and robot.has_coulomb else 0.0)
    return F.max(axis=0) + 0.5 * h * L + mb.G + dry, mb, tb


def tight_dict(tb: TightBound, names: list[str]) -> dict[str, object]:
    """The tight search as plain data: per joint the certified feedforward bound, the best value
    attained, where (q [rad or m], t [s]), their ratio and whether the search converged."""
    return {
        "region": tb.region, "seconds": tb.seconds, "boxes": tb.boxes, "rtol": tb.rtol,
        "time_guaranteed": tb.time_guaranteed,
        "joints": [{"joint": name, "bound": float(tb.bound[i]), "attained": float(tb.attained[i]),
                    "ratio": float(tb.ratio[i]), "converged": bool(tb.converged[i]),
                    "where_q": tb.where_q[i].tolist(), "where_t": float(tb.where_t[i])}
                   for i, name in enumerate(names)],
    }


#: Without a given rtol, :func:`bound_feedforward` tightens the tolerance a hundredfold while the
#: searches so far and the next (estimated at twice the last) fit in this share of the time
#: limit, down to :data:`REFINE_RTOL`.
REFINE_SHARE = 0.1
REFINE_RTOL = 1e-7

#: The ways the feedforward part of Eq. (15) is bounded: ``analytic`` (fast, loose) and
#: ``tight`` (a branch and bound, :mod:`~boundtrack.analysis.tight`; slower, close to the maxima).
METHODS = ("analytic", "tight")
#: What :func:`design_gains` keeps of the user's gains while it scales them: each joint's
#: k_d / sqrt(k_p) (its damping ratio), or its k_p / k_d.
KEEP = ("damping", "ratio")

TIGHT_METHOD = (
    "tight bound: a branch and bound over boxes of (q, t) with guaranteed Taylor, Fourier and "
    "lever bounds (boundtrack.analysis.tight), per joint the smaller of it and the analytic bound "
    "(both guaranteed)"
)


@dataclass(frozen=True)
class Feedforward:
    """The per-joint bound of the feedforward part of Eq. (15) [N.m or N] a certificate uses, and
    how it was obtained: the analytic bound; with ``method="tight"`` the smaller of it and the
    tight one, and ``tight`` holds the search (best attained values, where, ratio)."""

    value: np.ndarray
    model_bounds: ModelBounds
    trajectory_bounds: TrajectoryBounds
    method: str = "analytic"
    tight: TightBound | None = None

    @property
    def description(self) -> str:
        return TIGHT_METHOD if self.method == "tight" else METHOD


def bound_feedforward(
    robot: Robot,
    trajectory: Trajectory,
    duration: float,
    *,
    method: str = "analytic",
    within_limits: bool = False,
    coulomb: bool = False,
    spacing: float | None = None,
    time_limit: float | None = None,
    rtol: float | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> Feedforward:
    """The feedforward bound of a certificate by ``method`` (:data:`METHODS`) over every
    configuration (or ``within_limits`` the joint-limit box) and t in [0, ``duration``] [s];
    ``coulomb`` when the law compensates dry friction. ``time_limit`` [s]: the tight search's wall
    time (its bound stays guaranteed when it runs out, only less tight); ``rtol``: the relative
    gap between bound and best attained value at which it stops (default
    :data:`~boundtrack.analysis.tight.RTOL`, tightened while the search stays cheap:
    :data:`REFINE_SHARE`); ``progress``: called by the search every half second with the seconds
    spent (every search so far) and the largest bound / best value of a joint."""
    if method not in METHODS:
        raise UnknownNameError("certificate method", method, METHODS)
    if time_limit is not None:  # NaN or <= 0 would stop the search before it starts, unsaid
        time_limit = check_number(time_limit, "time_limit", "s", lower=0.0, strict=True)
    began = time.perf_counter()
    ff, mb, tb = feedforward_bound(robot, trajectory, duration, spacing=spacing,
                                   within_limits=within_limits, coulomb=coulomb)
    if method == "analytic":
        return Feedforward(value=ff, model_bounds=mb, trajectory_bounds=tb)
    from .tight import RTOL, TIME_LIMIT, tight_feedforward_bound

    # the time limit is the whole bound's: the analytic part (0.8 s on the Panda) counts
    limit = (TIME_LIMIT if time_limit is None else time_limit) - (time.perf_counter() - began)
    tol = RTOL if rtol is None else rtol
    spent, boxes = 0.0, 0
    while True:
        report = None if progress is None else (
            lambda seconds, ratio, before=spent: progress(before + seconds, ratio))
        tight = tight_feedforward_bound(robot, trajectory, duration, within_limits=within_limits,
                                        coulomb=coulomb, time_limit=limit - spent, rtol=tol,
                                        progress=report)
        last = tight.seconds
        spent, boxes = spent + last, boxes + tight.boxes
        tight = replace(tight, seconds=spent, boxes=boxes)  # the searches together
        # without a given rtol, a search that settles in a small share of its time is run again
        # a hundred times tighter (a 2-DOF arm settles in a tenth of a second: why stop at 2 %?)
        if rtol is not None or not tight.converged.all() or tol <= REFINE_RTOL \
                or spent + 2.0 * last > REFINE_SHARE * limit:
            break
        tol /= 100.0
    return Feedforward(value=np.minimum(ff, tight.bound), model_bounds=mb,
                       trajectory_bounds=tb, method="tight", tight=tight)


def feedforward_terms(robot: Robot, trajectory: Trajectory, duration: float, mb: ModelBounds,
                      spacing: float | None = None) -> dict[str, np.ndarray]:
    """Per joint, the largest value over t of each term of the feedforward bound [N.m or N]:
    ``inertia`` (sum_j Mbar_ij |q̈dj|), ``Coriolis`` (|q̇d|^T Gbar_i |q̇d|), ``friction``
    (f_vi |q̇di|) and ``gravity`` (Gbar_i): what takes the torque."""
    t = time_grid(duration, spacing)
    _, v, a = trajectory.evaluate_many(t)
    av, aa = np.abs(v), np.abs(a)
    return {
        "inertia": (aa @ mb.M.T).max(axis=0),
        "Coriolis": np.einsum("tj,ijk,tk->ti", av, mb.Gamma, av).max(axis=0),
        "friction": (av * robot.friction).max(axis=0),
        "gravity": np.asarray(mb.G, dtype=float),
    }


def explain_no_room(robot: Robot, terms: dict[str, np.ndarray], ff: np.ndarray,
                    target: np.ndarray, region: str, margin: float) -> str:
    """Why the feedforward bound leaves no torque for feedback: per joint short of room, the
    term that takes most of it and what would help."""
    parts, hints = [], set()
    less = f" less its {100 * margin:g} % margin" if margin else ""
    for i, j in enumerate(robot.joint_names):
        if ff[i] < target[i]:
            continue
        u = robot.effort_units[i]
        name = max(terms, key=lambda k: float(terms[k][i]))
        others = ", ".join(f"{k} {float(terms[k][i]):.3g}" for k in terms if k != name)
        parts.append(
            f"{name} on joint {j!r}: {float(terms[name][i]):.4g} {u} of the {target[i]:.4g} {u} "
            f"it may use (tau_M = {robot.effort_limit[i]:g} {u}{less}); feedforward bound "
            f"{ff[i]:.4g} {u} ({others} {u})"
        )
        if name == "gravity":
            hints.add("a lighter payload or a larger effort limit (--effort-limit)")
            if region == ALL_REGION:
                hints.add("the certificate within the joint limits (--within-limits; TOML "
                          "[certify] within_limits = true), which bounds gravity over the "
                          "joint-limit box only")
            else:
                hints.add("narrower joint limits")
        else:
            hints.add("a slower trajectory (smaller amplitude or frequency)")
    return (f"the feedforward bound over {region} leaves no torque for feedback: "
            + "; ".join(parts) + ". What would help: " + "; ".join(sorted(hints)))


def _other_fixes(margin: float, analytic: bool) -> str:
    """The end of :func:`design_gains`'s "no gains" message: a smaller margin (if one is
    asked), the tight bound (if the design was on the analytic one)."""
    return (("; or a smaller margin" if margin else "")
            + ("; or the tight bound (--method tight; method='tight'), which bounds the "
               "feedforward itself instead of each term by the triangle inequality"
               if analytic else ""))


def check_certifiable(controller: TrackingController, what: str) -> None:
    """Raise InputError unless Eq. (15) bounds the controller's torque
    (:attr:`TrackingController.certifiable`): a law of one's own is not bounded by it."""
    check_controller(controller, what)
    if controller.certifiable:
        return
    cls = type(controller)
    own = [m for m in LAW_METHODS if getattr(cls, m) is not getattr(TrackingController, m)]
    raise InputError(
        f"{what} bounds the torque of Eq. (14) by Eq. (15); {cls.__qualname__} overrides "
        f"{', '.join(own)}, a law it cannot bound. If |tau_i| <= |M_i q̈d + C_i q̇d + G_i + "
        "f_vi q̇di| + feedback_bound_i holds for it whatever q, e and xi, set "
        f"{cls.__qualname__}.bounded_by_eq15 = True (and override feedback_bound if its "
        "feedback differs); or certify a TrackingController with the same gains")


def _law_feedforward(controller: TrackingController, fw: Feedforward) -> np.ndarray:
    """The bound of the controller's own feedforward part [N.m or N]: ``fw``'s bound of Eq.
    (14)'s, or the gravity bound alone for a law that feeds G(q) forward and nothing else."""
    if controller.gravity_feedforward:
        return np.asarray(fw.model_bounds.G, dtype=float)
    return np.asarray(fw.value, dtype=float)


def certify(
    controller: TrackingController,
    trajectory: Trajectory,
    duration: float,
    *,
    margin: float = 0.0,
    spacing: float | None = None,
    with_attained: bool = False,
    within_limits: bool = False,
    method: str = "analytic",
    feedforward: Feedforward | None = None,
    time_limit: float | None = None,
    rtol: float | None = None,
) -> Certificate:
    """Certify that Eq. (14) keeps |tau_i| below tau_iM on [0, ``duration``] [s] (module doc).

    ``margin`` in [0, 1): joint i is certified when its bound is <= (1 - margin) tau_iM (and
    strictly below tau_iM). ``with_attained`` also samples the configuration maxima to show how
    tight the analytic bounds are. ``within_limits`` certifies only the runs whose q stays
    inside the position limits, with gravity bounded over that box (:attr:`Certificate.region`).
    ``method``: how the feedforward part is bounded (:data:`METHODS`; ``"tight"`` also reports
    the best attained values, :attr:`Certificate.tight`; ``time_limit`` [s] and ``rtol``: its
    search's budget and tolerance, :func:`bound_feedforward`). A ``feedforward`` from
    :func:`bound_feedforward` for the same arm, trajectory, duration and region is reused
    (the gains do not enter it).
    """
    if not (0.0 <= margin < 1.0):
        raise InputError(f"margin must be a fraction in [0, 1), got {margin!r}")
    check_certifiable(controller, "certify")
    robot = controller.robot
    fw = feedforward or bound_feedforward(
        robot, trajectory, duration, method=method, within_limits=within_limits,
        coulomb=controller.compensate_coulomb, spacing=spacing,
        time_limit=time_limit, rtol=rtol)
    ff, mb, tb = _law_feedforward(controller, fw), fw.model_bounds, fw.trajectory_bounds
    p = float(controller.saturation.p)
    fb = np.asarray(controller.feedback_bound, dtype=float)
    m_row, kc = mb.m_row, mb.k_c
    compensates = (controller.compensate_coulomb and robot.has_coulomb
                   and not controller.gravity_feedforward)  # a G-only law feeds no F_c forward
    dry = (robot.coulomb * np.tanh(tb.qd_abs / robot.coulomb_velocity) if compensates
           else np.zeros(robot.nv))
    motion = 0.0 if controller.gravity_feedforward else 1.0  # a G-only law has no M, C, F_v
    joints = []
    for i, name in enumerate(robot.joint_names):
        terms = dict(
            inertia_term=motion * float(m_row[i] * tb.qdd_norm),
            coriolis_term=motion * float(kc[i] * tb.qd_norm**2),
            gravity_term=float(mb.G[i]),
            friction_term=motion * float(robot.friction[i] * tb.qd_abs[i]),
            coulomb_term=float(dry[i]),
            feedback_term=float(fb[i]),
        )
        eq16 = float(sum(terms.values()))
        bound = float(ff[i] + fb[i])
        tau_m = float(robot.effort_limit[i])
        ok = bool(np.isfinite(bound) and bound < tau_m and bound <= (1.0 - margin) * tau_m)
        joints.append(JointCertificate(
            joint=name, tau_max=tau_m, eq16=eq16, feedforward=float(ff[i]), bound=bound,
            certified=ok, eq16_holds=bool(eq16 < tau_m), unit=robot.effort_units[i], **terms,
        ))
    return Certificate(
        robot=robot.name, joints=joints, margin=margin, trajectory_bounds=tb, model_bounds=mb,
        saturation=controller.saturation.name, p=p, method=fw.description,
        attained=attained(robot) if with_attained else None,
        time_guaranteed=tb.jerk_guaranteed and (fw.tight is None or fw.tight.time_guaranteed),
        region=mb.region, tight=fw.tight,
    )


def design_gains(
    controller: TrackingController,
    trajectory: Trajectory,
    duration: float,
    *,
    margin: float = 0.05,
    per_joint: bool = True,
    spacing: float | None = None,
    against: str = "bound",
    within_limits: bool = False,
    method: str = "analytic",
    feedforward: Feedforward | None = None,
    keep: str = "damping",
) -> Gains:
    """The largest gains keeping the certified bound <= (1 - margin) tau_iM on every joint.

    Each joint's feedback gets the room R_i = ((1 - margin) tau_iM - feedforward_i) / p, so that
    k_pi + k_di = R_i (K_e, K_xi, U unchanged). ``keep="damping"`` (default) keeps the user's
    k_di / sqrt(k_pi), the joint's damping ratio on any fixed inertia (friction aside): k_pi is
    scaled by x_i^2 and k_di by x_i, x_i = 2 R_i / (k_di + sqrt(k_di^2 + 4 k_pi R_i)), so more
    room raises the joint's bandwidth as sqrt(k_p) at the same damping ratio. ``keep="ratio"``
    scales both by one factor s_i = R_i / (k_pi + k_di), keeping k_pi / k_di: the damping ratio
    then grows as sqrt(s_i), and on a joint already damped past critical more room slows its
    convergence. ``per_joint=False`` uses the smallest factor (x_i or s_i) on every joint
    (keeping the ratios between joints too). ``against="eq16"`` designs against the printed
    right-hand side of Eq. (16) (its four feedforward terms maximized separately, never smaller
    than the certified bound) instead of the certified bound (``"bound"``). ``within_limits``
    designs against the certificate over the joint-limit box (:func:`certify`). ``method`` and
    ``feedforward``: the feedforward bound designed against, as in :func:`certify` (the tight
    bound leaves more room, so larger gains). ``keep``: :data:`KEEP`. Raises
    :class:`CheckFailed` naming the joints whose feedforward alone leaves no room, the term that
    takes it and what would help.
    """
    if against not in ("bound", "eq16"):
        raise InputError(f"against must be 'bound' or 'eq16', got {against!r}")
    if keep not in KEEP:
        raise InputError(f"keep must be one of {', '.join(map(repr, KEEP))}, got {keep!r}")
    if not (0.0 <= margin < 1.0):
        raise InputError(f"margin must be a fraction in [0, 1), got {margin!r}")
    check_certifiable(controller, "design_gains")
    robot = controller.robot
    p = float(controller.saturation.p)
    if not np.isfinite(p):
        raise InputError(
            f"controller {controller.name!r} uses an unbounded saturation "
            f"({controller.saturation.name}): no gain keeps Eq. (16); use a bounded one"
        )
    fw = feedforward or bound_feedforward(
        robot, trajectory, duration, method=method, within_limits=within_limits,
        coulomb=controller.compensate_coulomb, spacing=spacing)
    ff, mb, tb = _law_feedforward(controller, fw), fw.model_bounds, fw.trajectory_bounds
    if against == "eq16" and not controller.gravity_feedforward:  # a G-only law: ff is G's
        ff = (mb.m_row * tb.qdd_norm + mb.k_c * tb.qd_norm**2 + mb.G
              + robot.friction * tb.qd_abs)
    # aim 1e-9 (relative) below the target: certify's test is strict (bound < tau_M) and the
    # products below round, so exactly-on-target gains would fail their own certificate
    target = (1.0 - margin) * (1.0 - 1e-9) * robot.effort_limit
    room = target - ff
    if np.any(room <= 0):
        terms = feedforward_terms(robot, trajectory, duration, mb, spacing)
        raise CheckFailed(
            "no gains can keep Eq. (16): "
            + explain_no_room(robot, terms, ff, target, mb.region, margin)
            + _other_fixes(margin, fw.method == "analytic" and against == "bound"))
    g = controller.gains
    R = room / p
    if keep == "ratio":
        s = R / (g.kp + g.kd)
        if not per_joint:
            s = np.full_like(s, float(np.min(s)))
        return Gains.for_robot(robot, kp=g.kp * s, kd=g.kd * s, ke=g.ke, kxi=g.kxi, u=g.u)
    # k_p x^2 + k_d x = R: the root without cancellation (k_p = 0 allowed)
    x = 2.0 * R / (g.kd + np.sqrt(g.kd**2 + 4.0 * g.kp * R))
    if not per_joint:
        x = np.full_like(x, float(np.min(x)))
    return Gains.for_robot(robot, kp=g.kp * x**2, kd=g.kd * x, ke=g.ke, kxi=g.kxi, u=g.u)


# --------------------------------------------------------------------------------------------
# Proposition 1 (Eq. (26)), an estimate
# --------------------------------------------------------------------------------------------


def _alphas(sat: Saturation, sigma_m: float, eta: float) -> tuple[float, float]:
    """alpha_1 (property iv) and alpha_2(eta) (property vi) of a saturation, by their ratio
    sigma_m x / sat(x, sigma_m): alpha_1 its infimum over x > 0, alpha_2 its maximum on (0, eta]."""
    sig = np.array([sigma_m])
    xs = np.geomspace(1e-9, max(eta, 1e-9), 4001)
    ratio = sigma_m * xs / sat.func(xs, sig)
    big = np.geomspace(1e-9, 1e9, 4001)
    return float(np.min(sigma_m * big / sat.func(big, sig))), float(np.max(ratio))


@dataclass(frozen=True)
class Proposition1:
    """Eq. (26) estimated: T1(eta) and the largest eta for which it is positive (or 0)."""

    k_c: float
    alpha1: float
    alpha2: float
    eta: float
    t1: float
    eta_max: float
    #: The gains' smallest K_d entry and the trajectory's ||q̇d||max [rad/s] the estimate used.
    kd_min: float = float("nan")
    qd_norm: float = float("nan")
    #: The smallest K_d entry [N.m] (N on prismatic joints) at which Eq. (26) would hold at eta.
    kd_needed: float = float("nan")
    #: The largest ||q̇d||max [rad/s] at which it would hold at eta, with the gains as they are.
    qd_norm_allowed: float = float("nan")
    #: The units of e and ė (of eta): m and m/s on an arm of prismatic joints alone.
    units: tuple[str, str] = ("rad", "rad/s")

    @property
    def holds(self) -> bool:
        return self.t1 > 0

    def describe(self) -> str:
        head = (f"Proposition 1, Eq. (26) (ESTIMATE: k_c = {self.k_c:.4g} sampled from ||C(q, x)||/"
                f"||x||): T1 = {self.t1:.4g} at eta = {self.eta:.4g} {', '.join(self.units)} "
                f"(the initial ||(e, ė)||; alpha1 = {self.alpha1:.4g}, alpha2 = "
                f"{self.alpha2:.4g})")
        if self.holds:
            reach = (f"from initial states up to ||(e, ė)|| = {self.eta_max:.4g}"
                     if np.isfinite(self.eta_max) else "from any initial state")
            return (f"{head} -> holds: this sufficient condition guarantees that the tracking "
                    f"error converges to zero {reach}")
        reach = (f"; it holds for initial states with ||(e, ė)|| <= {self.eta_max:.4g}"
                 if self.eta_max > 0 else "")
        return (
            f"{head} -> not met. It is a sufficient condition for convergence, not a necessary "
            "one: the run may still converge (boundtrack track shows whether it does)"
            f"{reach}. It would hold at this eta with the smallest K_d >= {self.kd_needed:.4g} "
            f"(today {self.kd_min:.4g}), or a trajectory with ||q̇d||max <= "
            f"{self.qd_norm_allowed:.4g} {self.units[1]} (today {self.qd_norm:.4g})"
        )


def proposition1(
    controller: TrackingController,
    qd_norm_max: float,
    eta: float,
    k_c: float,
) -> Proposition1:
    """T1 = k_dm a1/k_xiM + f_vm (a1/k_xiM)^2 - k_c ||q̇d||M (a2(eta)/k_xim)^2 (Eq. (26))."""
    g = controller.gains
    sat = controller.saturation
    kxm, kxM = float(np.min(g.kxi)), float(np.max(g.kxi))
    kdm = float(np.min(g.kd))
    fvm = float(np.min(controller.robot.friction))

    def t1(e: float) -> tuple[float, float, float]:
        a1, a2 = _alphas(sat, kxm, e)
        return kdm * a1 / kxM + fvm * (a1 / kxM) ** 2 - k_c * qd_norm_max * (a2 / kxm) ** 2, a1, a2

    val, a1, a2 = t1(eta)
    lo_val = t1(1e-9)[0]
    if lo_val <= 0:
        eta_max = 0.0
    elif t1(1e6)[0] > 0:
        eta_max = float("inf")
    else:
        lo, hi = 1e-9, 1e6
        for _ in range(80):
            mid = np.sqrt(lo * hi)
            lo, hi = (mid, hi) if t1(mid)[0] > 0 else (lo, mid)
        eta_max = lo
    # T1 is affine in k_dm and in ||q̇d||M: the values at which it crosses zero at this eta
    gain = fvm * (a1 / kxM) ** 2
    coriolis = k_c * (a2 / kxm) ** 2
    kd_needed = max((coriolis * qd_norm_max - gain) * kxM / a1, 0.0)
    allowed = (kdm * a1 / kxM + gain) / coriolis if coriolis > 0 else float("inf")
    revolute = controller.robot.revolute
    units = (("rad", "rad/s") if revolute.all() else ("m", "m/s") if not revolute.any()
             else ("rad or m", "rad/s or m/s"))
    return Proposition1(k_c=k_c, alpha1=a1, alpha2=a2, eta=eta, t1=val, eta_max=eta_max,
                        kd_min=kdm, qd_norm=float(qd_norm_max), kd_needed=float(kd_needed),
                        qd_norm_allowed=float(allowed), units=units)
