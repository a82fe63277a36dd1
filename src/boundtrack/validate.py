"""Physical checks Pinocchio's URDF parser does not make.

Pinocchio silently accepts negative or NaN masses, inertias that are not positive definite or break
the triangle inequality, zero joint axes, lower > upper limits and massless leaf links (whose mass
matrix is singular, so ``aba`` returns NaN). Each check here names the link or joint at fault.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .errors import ModelError

if TYPE_CHECKING:
    from .robot import Robot

_SUPPORTED_TYPES = {"revolute", "continuous", "prismatic", "fixed", "floating", "planar"}


def validate_urdf_file(path: Path) -> ET.Element:
    """Check the file exists and is well-formed URDF XML; return its root element."""
    if not path.exists():
        raise ModelError(f"{path}: no such file; give the path of a .urdf file or a robot name")
    if not path.is_file():
        raise ModelError(f"{path}: is a folder, not a URDF file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"{path}: broken XML at line {exc.position[0]}: {exc}") from exc
    if root.tag != "robot":
        raise ModelError(f"{path}: the root element is <{root.tag}>, a URDF needs <robot>")
    for joint in root.findall("joint"):
        jname = joint.get("name", "?")
        jtype = joint.get("type")
        if jtype not in _SUPPORTED_TYPES:
            raise ModelError(
                f"{path}: joint {jname!r} has unknown type {jtype!r}; URDF joint types: "
                f"{', '.join(sorted(_SUPPORTED_TYPES))}"
            )
        axis = joint.find("axis")
        if axis is not None and jtype in {"revolute", "continuous", "prismatic"}:
            try:
                xyz = np.array([float(v) for v in axis.get("xyz", "1 0 0").split()])
            except ValueError as exc:
                raise ModelError(f"{path}: joint {jname!r}: axis xyz is not three numbers") from exc
            if xyz.size != 3 or not np.all(np.isfinite(xyz)) or np.linalg.norm(xyz) < 1e-12:
                raise ModelError(
                    f"{path}: joint {jname!r}: axis xyz={axis.get('xyz')!r} must be a finite, "
                    "non-zero 3-vector"
                )
        limit = joint.find("limit")
        if limit is not None and jtype in {"revolute", "prismatic"}:
            vals = {}
            for key in ("lower", "upper", "effort", "velocity"):
                raw = limit.get(key)
                if raw is None:
                    continue
                try:
                    vals[key] = float(raw)
                except ValueError as exc:
                    raise ModelError(
                        f"{path}: joint {jname!r}: <limit {key}={raw!r}> is not a number"
                    ) from exc
                if not np.isfinite(vals[key]):
                    raise ModelError(f"{path}: joint {jname!r}: <limit {key}> is {raw}, not finite")
            if vals.get("lower", 0.0) > vals.get("upper", 0.0):
                raise ModelError(
                    f"{path}: joint {jname!r}: lower limit {vals['lower']} > upper limit "
                    f"{vals['upper']}; swap them"
                )
    for link in root.findall("link"):
        lname = link.get("name", "?")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is not None:
            try:
                m = float(mass.get("value", "nan"))
            except ValueError:
                m = float("nan")
            if not np.isfinite(m) or m < 0:
                raise ModelError(
                    f"{path}: link {lname!r}: mass {mass.get('value')!r} must be a finite "
                    "number >= 0 [kg]"
                )
    return root


def _check_inertia(where: str, inertia: pin.Inertia) -> None:
    m = float(inertia.mass)
    if not np.isfinite(m) or m < 0:
        raise ModelError(f"{where}: mass {m} kg must be finite and >= 0")
    inertia_mat = np.asarray(inertia.inertia)
    if not np.all(np.isfinite(inertia_mat)) or not np.all(np.isfinite(inertia.lever)):
        raise ModelError(f"{where}: the inertia or centre of mass is not finite")
    if m == 0:
        return
    eig = np.linalg.eigvalsh(0.5 * (inertia_mat + inertia_mat.T))
    scale = max(1.0, float(np.max(np.abs(eig))))
    if eig[0] <= -1e-12 * scale:
        raise ModelError(
            f"{where}: the rotational inertia is not positive semi-definite (eigenvalues "
            f"{np.array2string(eig, precision=4)} kg.m^2)"
        )
    a, b, c = eig
    if a + b < c - 1e-9 * scale:
        raise ModelError(
            f"{where}: the principal inertias {a:.4g}, {b:.4g}, {c:.4g} kg.m^2 break the triangle "
            "inequality (the sum of any two must be at least the third)"
        )


def validate_model(robot: Robot) -> None:
    """Reject a model that is physically impossible or gives a singular mass matrix."""
    model = robot.model
    for jid in range(1, model.njoints):
        # model.inertias holds each joint's subtree-appended body inertia (fixed links merged)
        _check_inertia(f"{robot.source}: the body moved by joint {model.names[jid]!r}",
                       model.inertias[jid])
    lo, hi = robot.lower, robot.upper
    for i, j in enumerate(robot.joint_names):
        if lo[i] > hi[i]:
            raise ModelError(
                f"{robot.source}: joint {j!r}: lower limit {lo[i]} > upper limit {hi[i]}"
            )
    data = model.createData()
    rng = np.random.default_rng(0)
    for k in range(3):
        theta = np.zeros(robot.nv) if k == 0 else rng.uniform(-1.0, 1.0, robot.nv)
        theta = np.clip(theta, np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi))
        M = pin.crba(model, data, robot.configuration(theta))
        M = 0.5 * (M + M.T)
        eig = np.linalg.eigvalsh(M) if np.all(np.isfinite(M)) else np.array([np.nan])
        if not np.all(np.isfinite(eig)) or eig[0] <= 1e-10 * max(1.0, float(eig[-1])):
            # find the joint whose body carries no inertia
            culprit = next(
                (model.names[jid] for jid in range(model.njoints - 1, 0, -1)
                 if _subtree_mass(model, jid) <= 0.0),
                None,
            )
            where = f" (joint {culprit!r} moves no mass: give its child link an <inertial>)" if culprit else ""
            raise ModelError(
                f"{robot.source}: the mass matrix is singular or not positive definite{where}"
            )


def _subtree_mass(model: pin.Model, jid: int) -> float:
    total = 0.0
    for k in range(jid, model.njoints):
        parent = k
        while parent > jid:
            parent = model.parents[parent]
        if parent == jid:
            total += float(model.inertias[k].mass)
    return total
