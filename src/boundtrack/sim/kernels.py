"""Optional compiled kernels for the hot paths' arithmetic outside Pinocchio.

One sampled-data tick (:mod:`boundtrack.sim.sampled`, steps 2 and 4-6) and one continuous-time
right-hand side (:class:`boundtrack.sim.continuous.ClosedLoop`) are a dozen element-wise
operations on
nv-vectors around the Pinocchio calls; numpy spends ~0.3 us of call overhead on each, several
times the cost of the arithmetic for 2-7 joints. With numba installed
(``pip install "boundtrack[fast]"``) they run as one compiled loop over the joints, doing the
same IEEE operations in the same order (no fast-math, no fused multiply-add), so the results equal
the numpy path's except where numba's arctan/tanh round differently from numpy's in the last bit
(``tests/test_kernels.py`` checks both paths agree). The numpy path is always there and is used
when numba is missing, for robots with continuous joints, for saturations other than the built-in
``atan``, ``tanh`` and ``linear``, for subclasses of TrackingController (the right-hand side), and
when the environment sets ``BOUNDTRACK_NUMBA=0``.

Kernels are compiled on first use and cached on disk (numba's ``cache=True``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np

#: Built-in saturation -> code understood by the kernel (see :func:`saturation_code`).
SATURATION_CODES = {"atan": 0, "tanh": 1, "linear": 2}

#: Rows of the parameter block handed to the kernel, in order.
PARAMETER_ROWS = ("u", "ke", "kxi", "kp", "kd", "a", "b", "tau_max")


def flags(sat: int, friction: bool, clip: bool) -> int:
    """The kernel's ``flags``: saturation code (bits 0-1), add F_v q̇d (bit 2), clip (bit 3)."""
    return int(sat) | (4 if friction else 0) | (8 if clip else 0)


def tick_feedback(tau, q, qd, fvvd, w, p, flags):  # noqa: ANN001, ANN201
    """Steps 2, 4, 5 (after the RNEA) and 6 of one tick, joint by joint, in place.

    ``tau`` holds rnea(q, q̇d, q̈d) on entry and tau_k on return; ``fvvd`` = F_v q̇d; ``w`` =
    [r | e | xi] (3 nv) holds r_k on entry and [r_k+1 | e_k | xi_k] on return; ``p`` rows are
    :data:`PARAMETER_ROWS`; ``flags`` from :func:`flags` (one argument: each one costs call time).
    This is the kernel's source: compiled by numba, or run as plain Python in tests.
    """
    n = q.shape[0]
    sat = flags & 3
    friction = flags & 4
    clip = flags & 8
    for i in range(n):
        e = qd[i] - q[i]
        xi = p[0, i] * e - w[i]
        t = tau[i]
        if friction:
            t = t + fvvd[i]
        x1 = p[1, i] * e
        x2 = p[2, i] * xi
        if sat == 0:
            s1 = math.atan(x1)
            s2 = math.atan(x2)
        elif sat == 1:
            s1 = math.tanh(x1)
            s2 = math.tanh(x2)
        else:
            s1 = x1
            s2 = x2
        t = t + (p[3, i] * s1 + p[4, i] * s2)
        if clip:
            lo = -p[7, i]
            if t < lo:
                t = lo
            if t > p[7, i]:
                t = p[7, i]
        tau[i] = t
        w[n + i] = e
        w[2 * n + i] = xi
        w[i] = p[5, i] * w[i] + p[6, i] * e


def rhs_feedback(tau, y, qd, vd, p, out, flags):  # noqa: ANN001, ANN201
    """The continuous-time right-hand side's arithmetic outside Pinocchio, in place.

    :class:`boundtrack.sim.continuous.ClosedLoop` with y = [q | q̇ | rho]: e = q_d - q,
    xi = U (e - rho), tau = (rnea + F_v q̇d) + (K_p sat(K_e e) + K_d sat(K_xi xi)), clipped when
    asked, then the plant's net torque tau - F_v q̇ for ABA. ``tau`` holds rnea(q, q̇d, q̈d) on
    entry and the net torque on return; ``out`` (3 nv) receives q̇ and xi in its first and last
    thirds (ABA's accelerations go in the middle). ``p`` rows: u, ke, kxi, kp, kd, F_v, tau_max.
    """
    n = qd.shape[0]
    sat = flags & 3
    clip = flags & 8
    for i in range(n):
        e = qd[i] - y[i]
        xi = p[0, i] * (e - y[2 * n + i])
        t = tau[i] + p[5, i] * vd[i]
        x1 = p[1, i] * e
        x2 = p[2, i] * xi
        if sat == 0:
            s1 = math.atan(x1)
            s2 = math.atan(x2)
        elif sat == 1:
            s1 = math.tanh(x1)
            s2 = math.tanh(x2)
        else:
            s1 = x1
            s2 = x2
        t = t + (p[3, i] * s1 + p[4, i] * s2)
        if clip:
            lo = -p[6, i]
            if t < lo:
                t = lo
            if t > p[6, i]:
                t = p[6, i]
        v = y[n + i]
        tau[i] = t - p[5, i] * v
        out[i] = v
        out[2 * n + i] = xi


#: The kernels by name: their Python source (compiled on first use by :func:`compiled`).
KERNELS: dict[str, Callable[..., None]] = {"tick": tick_feedback, "rhs": rhs_feedback}
#: The argument types the hot paths pass (compiled eagerly; other layouts compile on demand).
SIGNATURES = {
    "tick": "void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], i8)",
    "rhs": "void(f8[::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[::1], i8)",
}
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


def _compile(
    numba: object, fn: Callable[..., None], signature: str
) -> Callable[..., None] | None:
    """Compile ``fn`` for ``signature`` with numba's disk cache; without it if the cache cannot
    be written (a read-only install, no writable home); None if numba cannot compile at all,
    so the numpy path is used."""
    for cache in (True, False):
        try:
            kernel = numba.njit(cache=cache, nogil=True)(fn)  # type: ignore[attr-defined]
            kernel.compile(signature)
            return kernel
        except Exception:  # noqa: BLE001 (any failure leaves the numpy path, never a crash)
            continue
    return None


def saturation_code(sat: object) -> int | None:
    """The kernel's code for a built-in saturation (by its function, so a user's replacement
    registered under the same name is not mistaken for it), or None."""
    from ..control import saturation as S

    codes = {S._atan: 0, S._tanh: 1, S._linear: 2}
    return codes.get(getattr(sat, "func", None))


def parameters(u, ke, kxi, kp, kd, a, b, tau_max) -> np.ndarray:  # noqa: ANN001
    """The (8, nv) parameter block of :func:`tick_feedback` (rows :data:`PARAMETER_ROWS`)."""
    return np.ascontiguousarray(np.vstack([u, ke, kxi, kp, kd, a, b, tau_max]), dtype=float)
