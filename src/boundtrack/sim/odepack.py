"""LSODA over a whole run: ODEPACK's compiled driver in scipy, without the rest of scipy.integrate.

``scipy.integrate.odeint`` is a thin Python wrapper of scipy's compiled ``_odepack`` module. On
this library's machines ``import scipy.integrate`` takes ~0.4 s (its package imports its
quadrature and boundary-value solvers, and through them scipy.special, scipy.optimize and
scipy.sparse), longer than the five simulations of ``boundtrack reproduce`` together, none of
which it needs. :func:`odeint` calls the same compiled function, with the arguments the wrapper
passes, from the extension file loaded by itself (in ~5 ms; it is not entered in
``sys.modules``, so ``scipy.integrate`` imported later is scipy's own, whole). Where that does
not work (the file is missing, or another scipy's extension does not integrate a known equation
to its known solution with those arguments), ``scipy.integrate.odeint`` is used. Both give the
same numbers, bit for bit: one compiled LSODA, called with the same arguments.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import math
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

#: ODEPACK's status of a run that reached its last output time (``istate`` 2).
SUCCESS = 2

_EXTENSION: list[ModuleType | None] = []  # [] not tried yet; [None] scipy's wrapper instead


def _load() -> ModuleType | None:
    """scipy's ``_odepack`` extension loaded from its file, or None where it cannot be (then
    ``scipy.integrate.odeint`` serves)."""
    import scipy  # the package only: its submodules load lazily

    folder = Path(scipy.__file__).parent / "integrate"
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = folder / f"_odepack{suffix}"
        if path.is_file():
            break
    else:
        return None
    try:
        name = "scipy.integrate._odepack"  # its init function's name: the one it was built as
        loader = importlib.machinery.ExtensionFileLoader(name, str(path))
        spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
        if spec is None:
            return None
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
        # y' = -y from y(0) = 1: e^-1 at t = 1, or another scipy's call differs from ours
        y, _, status = _call(module, lambda t, y: -y, np.array([1.0]), np.array([0.0, 1.0]),
                             1e-10, 1e-12, 500)
    except Exception:  # noqa: BLE001 (any failure: scipy's own wrapper instead)
        return None
    if status != SUCCESS or not math.isclose(float(y[-1, 0]), math.exp(-1.0), rel_tol=1e-8):
        return None
    return module


def _extension() -> ModuleType | None:
    if not _EXTENSION:
        _EXTENSION.append(_load())
    return _EXTENSION[0]


def _call(module: ModuleType, func: Callable[[float, np.ndarray], np.ndarray], y0: np.ndarray,
          t: np.ndarray, rtol: float, atol: float, mxstep: int
          ) -> tuple[np.ndarray, dict[str, Any], int]:
    """The compiled driver with the arguments ``scipy.integrate.odeint(func, y0, t,
    rtol=rtol, atol=atol, mxstep=mxstep, full_output=True, tfirst=True)`` passes to it (its
    defaults for the others)."""
    args, dfun, col_deriv, ml, mu, full_output = (), None, 0, -1, -1, 1
    tcrit, h0, hmax, hmin, ixpr, mxhnil, mxordn, mxords, tfirst = None, 0.0, 0.0, 0.0, 0, 0, \
        12, 5, 1
    y, info, status = module.odeint(func, y0.copy(), t.copy(), args, dfun, col_deriv, ml, mu,
                                    full_output, rtol, atol, tcrit, h0, hmax, hmin, ixpr,
                                    mxstep, mxhnil, mxordn, mxords, tfirst)
    return y, info, int(status)


def odeint(func: Callable[[float, np.ndarray], np.ndarray], y0: np.ndarray, t: np.ndarray,
           rtol: float, atol: float, mxstep: int) -> tuple[np.ndarray, dict[str, Any], bool]:
    """LSODA from ``t[0]`` with y(t[0]) = ``y0``, y' = ``func(t, y)``: (the states at the times
    ``t``, ODEPACK's counters as ``odeint``'s ``full_output`` gives them (``nst``, ``nfe``,
    ...), whether it reached ``t[-1]``). An exception ``func`` raises ends the call and
    propagates. A failed run gives no warning: the caller says why it failed."""
    module = _extension()
    if module is not None:
        y, info, status = _call(module, func, np.asarray(y0, dtype=float),
                                np.asarray(t, dtype=float), rtol, atol, mxstep)
        return y, info, status == SUCCESS
    import warnings

    from scipy.integrate import odeint as scipy_odeint

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a failing run's ODEintWarning: the caller says why
        y, info = scipy_odeint(func, y0, t, tfirst=True, rtol=rtol, atol=atol,
                               full_output=True, mxstep=mxstep)
    return y, info, info["message"] == "Integration successful."
