"""Optional compiled loops for the arithmetic around the Pinocchio calls (``boundtrack[fast]``).

The sampled-data tick (:mod:`boundtrack.sim.tick`) and the continuous-time right-hand side
(:mod:`boundtrack.sim.continuous`) are a dozen element-wise operations per joint around one RNEA
call; numpy spends ~0.3 us of call overhead on each, more than the arithmetic for 2-7 joints.
With numba these run as one compiled loop doing the same IEEE operations in the same order (no
fast-math), so results equal the numpy path's except where numba's arctan/tanh round differently
in the last bit. The feedback of Eq. (14) is written once here, :func:`feedback_entry`, for both
kernels, and is checked against :func:`boundtrack.control.law.bounded_feedback` by the tests. When
the kernels apply is decided by :class:`boundtrack.sim.tick.Law` (see docs/architecture.md).
"""

from __future__ import annotations

import math
import os
import types
from collections.abc import Callable

import numpy as np

from ..control import saturation as sat_module

#: Rows of the tick's parameter block, in order (one column per member and joint); ``sat`` is
#: the entry's saturation code (:data:`SATURATION_CODES`), so members may differ in it.
PARAMETER_ROWS = ("u", "ke", "kxi", "kp", "kd", "a", "b", "tau_max", "sat")


def flags(sat: int, friction: bool, clip: bool) -> int:
    """The kernels' ``flags``: saturation code (bits 0-1), add F_v q̇d (bit 2), clip (bit 3)."""
    return int(sat) | (4 if friction else 0) | (8 if clip else 0)


def feedback_entry(e, xi, ke, kxi, kp, kd, sat):  # noqa: ANN001, ANN201
    """k_p sat(e, k_e) + k_d sat(xi, k_xi) for one joint: Eq. (14)'s feedback, code ``sat``."""
    x1 = ke * e
    x2 = kxi * xi
    if sat == 0:
        s1 = math.atan(x1)
        s2 = math.atan(x2)
    elif sat == 1:
        s1 = math.tanh(x1)
        s2 = math.tanh(x2)
    else:
        s1 = x1
        s2 = x2
    return kp * s1 + kd * s2


def clip_entry(t, lim):  # noqa: ANN001, ANN201
    """t clipped to [-lim, lim] (what np.minimum(np.maximum(t, -lim), lim) gives)."""
    lo = -lim
    if t < lo:
        t = lo
    if t > lim:
        t = lim
    return t


def tick_feedback(tau, q, qd, fvvd, w, p, flags):  # noqa: ANN001, ANN201
    """One sampled-data tick after the RNEA, for every (member, joint) entry, in place.

    Entries are member-major (m = B n): ``tau`` (m,) holds rnea(q, q̇d, q̈d) on entry and tau_k
    on return; ``q`` (m,) the joint angles; ``qd`` (n,) the shared q_d; ``fvvd`` (m,) F_v q̇d;
    ``w`` (3, m) rows [r | e | xi], r_k on entry and [r_k+1 | e_k | xi_k] on return; ``p``
    (9, m) rows :data:`PARAMETER_ROWS`; ``flags`` from :func:`flags` (its saturation bits unused:
    the code is per entry, row ``sat``).
    """
    m = q.shape[0]
    n = qd.shape[0]
    for j in range(m):
        sat = int(p[8, j])
        e = qd[j % n] - q[j]
        xi = p[0, j] * e - w[0, j]
        t = tau[j]
        if flags & 4:
            t = t + fvvd[j]
        t = t + feedback_entry(e, xi, p[1, j], p[2, j], p[3, j], p[4, j], sat)
        if flags & 8:
            t = clip_entry(t, p[7, j])
        tau[j] = t
        w[1, j] = e
        w[2, j] = xi
        w[0, j] = p[5, j] * w[0, j] + p[6, j] * e


def rhs_feedback(tau, y, qd, vd, p, out, flags):  # noqa: ANN001, ANN201
    """The continuous-time right-hand side's arithmetic outside Pinocchio, in place.

    y = [q | q̇ | rho]: e = q_d - q, xi = U (e - rho), tau = (rnea + F_v q̇d) + feedback, clipped
    when asked, then the plant's net torque tau - F_v q̇ for ABA. ``tau`` holds rnea(q, q̇d, q̈d)
    on entry and the net torque on return; ``out`` (3 nv) receives q̇ and xi in its first and last
    thirds. ``p`` rows: u, ke, kxi, kp, kd, F_v, tau_max. Compiled, on arrays; or as it is, on
    Python lists of floats (the continuous simulator without numba, for a few joints: a third of
    numpy's cost on arrays this small), giving the same numbers.
    """
    n = len(qd)
    sat = flags & 3
    for i in range(n):
        e = qd[i] - y[i]
        xi = p[0][i] * (e - y[2 * n + i])
        t = tau[i] + p[5][i] * vd[i]
        t = t + feedback_entry(e, xi, p[1][i], p[2][i], p[3][i], p[4][i], sat)
        if flags & 8:
            t = clip_entry(t, p[6][i])
        v = y[n + i]
        tau[i] = t - p[5][i] * v
        out[i] = v
        out[2 * n + i] = xi


#: The kernels by name: their Python source (compiled on first use by :func:`compiled`).
KERNELS: dict[str, Callable[..., None]] = {"tick": tick_feedback, "rhs": rhs_feedback}
#: The argument types the hot paths pass (compiled eagerly; other layouts compile on demand).
SIGNATURES = {
    "tick": "void(f8[::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[:, ::1], i8)",
    "rhs": "void(f8[::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[::1], i8)",
}
#: Helpers the kernels call, compiled first and handed to them.
HELPERS = ("feedback_entry", "clip_entry")
_COMPILED: dict[str, Callable[..., None] | None] = {}


def enabled() -> bool:
    """Whether the compiled kernels may be used (numba importable, not BOUNDTRACK_NUMBA=0)."""
    if os.environ.get("BOUNDTRACK_NUMBA", "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    return compiled("tick") is not None


def compiled(name: str = "tick") -> Callable[..., None] | None:
    """The numba-compiled kernel ``name`` of :data:`KERNELS`, or None without numba."""
    if name not in _COMPILED:
        try:
            import numba
        except ImportError:
            _COMPILED[name] = None
        else:
            _COMPILED[name] = _compile(numba, KERNELS[name], SIGNATURES[name])
    return _COMPILED[name]


def _with_compiled_helpers(numba: object, fn: Callable[..., None]) -> Callable[..., None]:
    """``fn`` whose calls to :data:`HELPERS` go to their compiled versions."""
    helpers = {h: numba.njit(inline="always")(globals()[h]) for h in HELPERS}  # type: ignore
    return types.FunctionType(fn.__code__, {**fn.__globals__, **helpers}, fn.__name__,
                              fn.__defaults__, fn.__closure__)


def _compile(
    numba: object, fn: Callable[..., None], signature: str
) -> Callable[..., None] | None:
    """Compile ``fn`` for ``signature``, with numba's disk cache where it can be written; None
    if numba cannot compile at all, so the numpy path is used."""
    for cache in (True, False):
        try:
            kernel = numba.njit(cache=cache, nogil=True)(  # type: ignore[attr-defined]
                _with_compiled_helpers(numba, fn))
            kernel.compile(signature)
            return kernel
        except Exception:  # noqa: BLE001 (any failure leaves the numpy path, never a crash)
            continue
    return None


#: Built-in saturation functions -> kernel code, by identity (a user's replacement registered
#: under the same name is a different function and gets no code).
SATURATION_CODES = {sat_module.atan_function: 0, sat_module.tanh_function: 1,
                    sat_module.linear_function: 2}


def saturation_code(sat: object) -> int | None:
    """The kernels' code for a built-in saturation (by its function), or None."""
    return SATURATION_CODES.get(getattr(sat, "func", None))


def parameters(u, ke, kxi, kp, kd, a, b, tau_max, sat) -> np.ndarray:  # noqa: ANN001
    """The (9, m) parameter block of :func:`tick_feedback` (rows :data:`PARAMETER_ROWS`),
    each argument (n,) or (B, n) (``sat``: the codes per entry), flattened member-major."""
    rows = [np.asarray(x, dtype=float).reshape(-1)
            for x in (u, ke, kxi, kp, kd, a, b, tau_max, sat)]
    return np.ascontiguousarray(np.vstack(rows))
