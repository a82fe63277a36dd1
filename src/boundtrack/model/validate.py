"""Checks on robot descriptions that Pinocchio's URDF parser does not make.

Pinocchio (through urdfdom) silently accepts negative or NaN masses, inertias that are not positive
definite or break the triangle inequality, zero joint axes, lower > upper limits and massless leaf
links (whose mass matrix is singular, so ``aba`` returns NaN). It also drops a malformed
``<inertial>`` with a note on the C++ standard error and loads the link as massless. Its own
rejections (broken XML, unknown joint types, cycles, a revolute joint without ``<limit>``) read
"does not contain a valid URDF model" and name nothing.

Two layers, both collecting every problem they find (one line each, naming the file, the link or
joint, its line in the file, what is wrong and the fix):

- :func:`validate_urdf_file` reads the XML itself, before Pinocchio: file, syntax, names, tree
  structure, numbers, masses, inertias, axes, limits.
- :func:`validate_model` checks the built :class:`~boundtrack.model.robot.Robot` (also one made
from a
  Pinocchio model by hand): body inertias, joint axes, limits, effort limits, friction, and that
  the mass matrix is positive definite at a few configurations.

:func:`build_model` runs Pinocchio's parser with its C++ standard error captured, so its notes turn
into one :class:`~boundtrack.errors.ModelError` instead of lines on the terminal.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from xml.parsers import expat

import numpy as np
import pinocchio as pin

from .._io import existing_file
from ..errors import ModelError
from .dynamics import plant_friction

if TYPE_CHECKING:
    from .robot import Robot

#: Joint types of the URDF specification.
URDF_JOINT_TYPES = ("continuous", "fixed", "floating", "planar", "prismatic", "revolute")
_ONE_DOF = {"revolute", "continuous", "prismatic"}
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
#: Relative slack on the inertia checks: URDF files print inertias rounded to a few digits, and a
#: thin disc (izz = ixx + iyy) or rod (izz = 0) sits exactly on the triangle-inequality boundary.
INERTIA_RTOL = 1e-4
#: Largest radius of gyration sqrt(I/m) [m] a link may have (a tiny mass with a normal inertia
#: is a unit or typing error).
MAX_GYRATION = 1e3
#: Largest mass [kg] a moving body may have, and largest distance [m] from a moving link's frame
#: to its centre of mass or to a child joint. Beyond them a number is a unit or typing error (the
#: arms of example-robot-data stay below 1e3 kg and 10 m), and the certificate's products of
#: masses and lengths would overflow (a 1e300 kg link passed the checks, then printed numpy's
#: overflow warnings and bounds of 1e300 N.m).
MAX_MASS = 1e6
MAX_LENGTH = 1e4
#: A joint whose diagonal entry of M is at most this [kg.m^2 or kg] moves no inertia.
MIN_JOINT_INERTIA = 1e-12
#: Problems listed at most in one error (the rest are counted).
MAX_PROBLEMS = 20


# ----------------------------------------------------------------------------------------------
# XML with line numbers


class _Document:
    """A parsed URDF: the root element and the line of each element in the file."""

    def __init__(self, path: Path, root: ET.Element, lines: dict[int, int]) -> None:
        self.path = path
        self.root = root
        self._lines = lines

    def where(self, elem: ET.Element, kind: str | None = None) -> str:
        """``path: joint 'j2' (line 57)`` for an element (its tag and name by default)."""
        kind = kind or elem.tag
        name = elem.get("name")
        label = f"{kind} {name!r}" if name else f"a <{elem.tag}> without a name"
        line = self._lines.get(id(elem))
        return f"{self.path}: {label}" + (f" (line {line})" if line else "")


def _parse(path: Path) -> _Document:
    """Parse ``path`` with expat, recording each element's line."""
    builder = ET.TreeBuilder()
    lines: dict[int, int] = {}
    parser = expat.ParserCreate()

    def start(tag: str, attrs: dict[str, str]) -> None:
        elem = builder.start(tag, attrs)
        lines[id(elem)] = parser.CurrentLineNumber

    parser.StartElementHandler = start
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.data
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ModelError(f"{path}: cannot be read ({exc.strerror or exc})") from exc
    try:
        parser.Parse(data, True)
        root = builder.close()
    except expat.ExpatError as exc:
        raise ModelError(
            f"{path}: broken XML at line {exc.lineno}, column {exc.offset + 1}: "
            f"{expat.ErrorString(exc.code)}; fix the file (an XML checker such as "
            "`xmllint --noout` shows the spot)"
        ) from exc
    except AssertionError as exc:  # TreeBuilder on unbalanced input
        raise ModelError(f"{path}: broken XML ({exc})") from exc
    doc = _Document(path, root, lines)
    _check_encoding(doc, data)
    return doc


def _check_encoding(doc: _Document, data: bytes) -> None:
    """Pinocchio's parser (tinyxml2) reads the bytes as UTF-8 whatever the XML declaration says:
    UTF-16 does not parse at all, and a Latin-1 name reaches Python as bytes that cannot be
    decoded. A file that is not UTF-8 is refused when it is UTF-16/32 or when a name or other
    attribute holds a non-ASCII character (non-ASCII comments are harmless)."""
    try:
        data.decode("utf-8")
        return
    except UnicodeDecodeError:
        pass
    fix = ("Pinocchio's URDF parser reads UTF-8 only: save the file as UTF-8 (and declare "
           'encoding="UTF-8" or no encoding)')
    if b"\x00" in data or data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise ModelError(f"{doc.path}: the file is UTF-16 or UTF-32 text; {fix}")
    for elem in doc.root.iter():
        for key, value in elem.attrib.items():
            if not value.isascii():
                raise ModelError(
                    f"{doc.where(elem)}: {key}={value!r} is not ASCII and the file is not UTF-8; "
                    f"{fix}"
                )


def _numbers(text: str | None) -> list[float] | None:
    """The numbers in a URDF attribute like ``"0 1 0"``; None when one is not a plain number."""
    if text is None:
        return None
    parts = text.split()
    if not all(_NUMBER.match(p) for p in parts):
        return None
    return [float(p) for p in parts]


def _number_problem(raw: str | None, what: str, unit: str, count: int = 1) -> str | None:
    """Why ``raw`` is not ``count`` finite numbers (None when it is)."""
    if raw is None:
        return f"{what} is missing"
    parts = raw.split()
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        vals = None
    if vals is not None and not all(np.isfinite(vals)):
        return f"{what}={raw!r} is not finite; give finite numbers [{unit}]"
    if vals is None or not all(_NUMBER.match(x) for x in parts):
        return f"{what}={raw!r} is not {'a number' if count == 1 else f'{count} numbers'} [{unit}]"
    if len(vals) != count:
        return f"{what}={raw!r} has {len(vals)} numbers, expected {count} [{unit}]"
    return None


# ----------------------------------------------------------------------------------------------
# Layer 1: the URDF file


def validate_urdf_file(path: str | os.PathLike[str]) -> ET.Element:
    """Check a URDF file before Pinocchio reads it; return its root element.

    Raises :class:`ModelError` listing every problem found, one per line.
    """
    p = existing_file(path, ModelError,
                      missing="no such file; give the path of a .urdf file or a robot name",
                      kind="a URDF file", give="give the path of a .urdf file")
    doc = _parse(p)
    with np.errstate(all="ignore"):  # huge numbers overflow; the checks below say so in words
        return _validate_document(doc)


def _validate_document(doc: _Document) -> ET.Element:
    p = doc.path
    if doc.root.tag != "robot":
        raise ModelError(f"{p}: the root element is <{doc.root.tag}>, a URDF needs <robot>")
    problems: list[str] = []
    bodies: dict[str, tuple[float, np.ndarray]] = {}
    links = _check_links(doc, problems, bodies)
    joints = _check_joints(doc, links, problems)
    welded: set[str] = set()
    if not problems:
        welded = _check_tree(doc, links, joints, problems)
        if not problems:
            _check_lengths(doc, links, joints, welded, problems)
    if not problems and not any(j.get("type") != "fixed" for j in joints.values()):
        problems.append(
            f"{p}: the model has no actuated joint: "
            + ("every joint is fixed; give the joints that move" if joints
               else "it has no <joint>; add the arm's joints, each of")
            + ' type="revolute", "continuous" or "prismatic" (with their <limit>)'
        )
    for name, (m, I) in bodies.items():
        if name not in welded:
            why = _inertia_problem(m, I)
        elif m < 0:  # a welded link never moves (its inertia never enters M(q)), yet is wrong
            why = (f"mass {m:g} kg is negative; a mass must be >= 0 [kg] (the link does not "
                   "move, but its number is wrong)")
        else:
            why = None
        if why:
            problems.append(f"{doc.where(links[name])}: {why}")
    _raise(problems)
    return doc.root


def _too_far(raw: str | None, what: str) -> str | None:
    """Why the offset ``raw`` ("x y z" [m]) is beyond :data:`MAX_LENGTH` (None when it is not)."""
    xyz = _numbers(raw)
    if not xyz:
        return None
    distance = float(np.linalg.norm(xyz))
    if distance <= MAX_LENGTH:
        return None
    return (f"{what} xyz={raw!r} is {distance:.4g} m away, beyond {MAX_LENGTH:g} m; check the "
            "length and its unit [m]")


def _check_lengths(
    doc: _Document,
    links: dict[str, ET.Element],
    joints: dict[str, ET.Element],
    welded: set[str],
    problems: list[str],
) -> None:
    """Centres of mass of moving links, and joints below the first moving one, within
    :data:`MAX_LENGTH` of their link's frame (where the arm stands, the offsets of the links
    welded to the root, may be any distance)."""
    for name, link in links.items():
        origin = link.find("inertial/origin")
        why = None if name in welded or origin is None else _too_far(
            origin.get("xyz"), "its centre of mass <inertial><origin>")
        if why:
            problems.append(f"{doc.where(link)}: {why}")
    for joint in joints.values():
        origin = joint.find("origin")
        parent = joint.find("parent").get("link")  # type: ignore[union-attr]
        why = None if parent in welded or origin is None else _too_far(
            origin.get("xyz"), f"its <origin> on link {parent!r}")
        if why:
            problems.append(f"{doc.where(joint)}: {why}")


def _raise(problems: list[str]) -> None:
    if not problems:
        return
    shown = problems[:MAX_PROBLEMS]
    if len(problems) > MAX_PROBLEMS:
        shown.append(f"... and {len(problems) - MAX_PROBLEMS} more problems")
    raise ModelError("\n".join(shown))


def _uniquely_named(
    doc: _Document, elements: list[ET.Element], tag: str, problems: list[str]
) -> Iterator[tuple[str, ET.Element, str]]:
    """(name, element, where) of each ``<tag>`` with a name not seen before; the others are
    reported in ``problems`` (missing or repeated name) and skipped."""
    seen: set[str] = set()
    for element in elements:
        where = doc.where(element)
        name = element.get("name")
        if not name:
            problems.append(f"{where}: every <{tag}> needs a unique name=")
            continue
        if name in seen:
            problems.append(f"{where}: a second {tag} named {name!r}; {tag} names must be unique")
            continue
        seen.add(name)
        yield name, element, where


def _check_links(
    doc: _Document, problems: list[str], bodies: dict[str, tuple[float, np.ndarray]]
) -> dict[str, ET.Element]:
    """Names, and the numbers of each ``<inertial>`` (parsed into ``bodies``)."""
    links: dict[str, ET.Element] = {}
    for name, link, where in _uniquely_named(doc, doc.root.findall("link"), "link", problems):
        links[name] = link
        inertial = link.find("inertial")
        extra = len(link.findall("inertial")) - 1
        if extra > 0:
            first = inertial.find("mass") if inertial is not None else None
            kept = "" if first is None else f" (mass {first.get('value')} kg)"
            problems.append(
                f"{where}: {extra + 1} <inertial> elements; a link has one, and the URDF parser "
                f"reads the first{kept} and drops the others: merge them into one <inertial> "
                "(the masses added, the centre of mass and the inertia combined about it)")
        if inertial is not None:
            body = _read_inertial(where, inertial, problems)
            if body is not None:
                bodies[name] = body
    if not links:
        problems.append(f"{doc.path}: the <robot> has no <link>")
    return links


def _read_inertial(
    where: str, inertial: ET.Element, problems: list[str]
) -> tuple[float, np.ndarray] | None:
    """(mass [kg], rotational inertia [kg.m^2]) of an ``<inertial>``, or None after a problem."""
    origin = inertial.find("origin")
    if origin is not None:
        for key in ("xyz", "rpy"):
            if origin.get(key) is not None:
                why = _number_problem(origin.get(key), f"<inertial><origin {key}>", "m or rad", 3)
                if why:
                    problems.append(f"{where}: {why}")
    mass = inertial.find("mass")
    if mass is None:
        problems.append(
            f"{where}: <inertial> has no <mass value=...> [kg] (Pinocchio would load the link as "
            "massless); add it, or remove the <inertial> of a link that carries no mass"
        )
        return None
    why = _number_problem(mass.get("value"), "<mass value>", "kg")
    if why:
        problems.append(f"{where}: {why}")
        return None
    m = float(mass.get("value", "nan"))
    inertia = inertial.find("inertia")
    if inertia is None:
        problems.append(
            f"{where}: <inertial> has no <inertia ixx= ixy= ixz= iyy= iyz= izz=> [kg.m^2] "
            "(Pinocchio would load the link as massless); add it"
        )
        return None
    vals = {}
    for key in _INERTIA_KEYS:
        why = _number_problem(inertia.get(key), f"<inertia {key}>", "kg.m^2")
        if why:
            problems.append(f"{where}: {why}")
            return None
        vals[key] = float(inertia.get(key, "nan"))
    I = np.array(
        [
            [vals["ixx"], vals["ixy"], vals["ixz"]],
            [vals["ixy"], vals["iyy"], vals["iyz"]],
            [vals["ixz"], vals["iyz"], vals["izz"]],
        ]
    )
    return m, I


def _inertia_problem(m: float, I: np.ndarray) -> str | None:
    """Why mass ``m`` [kg] and rotational inertia ``I`` [kg.m^2] about the centre of mass are not a
    rigid body (None when they are): m > 0 (or m = 0 and I = 0, a massless frame), I symmetric
    positive semi-definite, and its principal moments obey the triangle inequality."""
    if not np.isfinite(m):
        return f"mass {m} kg is not finite"
    if not np.all(np.isfinite(I)):
        return "the rotational inertia is not finite"
    if m < 0:
        return f"mass {m:g} kg is negative; a mass must be > 0 [kg]"
    if m > MAX_MASS:
        return f"mass {m:.4g} kg is beyond {MAX_MASS:g} kg; check the mass and its unit [kg]"
    if m == 0:
        if np.any(I != 0):
            return (
                "mass 0 kg with a non-zero rotational inertia: a body with inertia has mass; give "
                "its mass (> 0 kg), or zero the inertia of a massless frame"
            )
        return None
    eig = _eigvalsh_scaled(0.5 * I + 0.5 * I.T)
    if eig is None:
        return "the rotational inertia is too large to compute with"
    scale = float(np.max(np.abs(eig)))
    if scale == 0.0:
        return None  # a point mass
    gyration = float(np.sqrt(scale / m))
    if not gyration <= MAX_GYRATION:
        return (
            f"rotational inertia {scale:.4g} kg.m^2 with mass {m:.4g} kg: its radius of gyration "
            f"sqrt(I/m) = {gyration:.3g} m is beyond {MAX_GYRATION:g} m; check the mass and the "
            "inertia units [kg, kg.m^2]"
        )
    # rounding of the printed digits, and 1 um of radius of gyration
    slack = INERTIA_RTOL * scale + 1e-12 * m
    if eig[0] < -slack:
        return (
            f"the rotational inertia is not positive semi-definite (principal moments "
            f"{_fmt(eig)} kg.m^2); check the signs of ixx, iyy, izz and the size of ixy, ixz, iyz"
        )
    a, b, c = eig
    if a + b < c - slack:
        return (
            f"the principal moments {_fmt(eig)} kg.m^2 break the triangle inequality "
            f"({a:.4g} + {b:.4g} < {c:.4g}): no rigid body has them; the largest may be at most "
            "the sum of the other two"
        )
    return None


def _eigvalsh_scaled(A: np.ndarray) -> np.ndarray | None:
    """Eigenvalues of the symmetric ``A``, computed on A / max|A| so huge entries do not overflow;
    None when they cannot be computed (entries overflowing to inf)."""
    top = float(np.max(np.abs(A)))
    if top == 0.0:
        return np.zeros(A.shape[0])
    if not np.isfinite(top):
        return None
    try:
        with np.errstate(all="ignore"):
            eig = np.linalg.eigvalsh(A / top) * top
    except np.linalg.LinAlgError:
        return None
    return eig if np.all(np.isfinite(eig)) else None


def _fmt(x: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in x) + "]"


def _check_joints(
    doc: _Document, links: dict[str, ET.Element], problems: list[str]
) -> dict[str, ET.Element]:
    joints: dict[str, ET.Element] = {}
    elements = doc.root.findall("joint")
    names = {j.get("name") for j in elements}
    for name, joint, where in _uniquely_named(doc, elements, "joint", problems):
        joints[name] = joint
        jtype = joint.get("type")
        if jtype not in URDF_JOINT_TYPES:
            got = "no type=" if jtype is None else f"unknown type {jtype!r}"
            problems.append(f"{where}: {got}; URDF joint types: {', '.join(URDF_JOINT_TYPES)}")
            continue
        for role in ("parent", "child"):
            elem = joint.find(role)
            target = elem.get("link") if elem is not None else None
            if not target:
                problems.append(f"{where}: no <{role} link=...>; a joint connects two links")
            elif target not in links:
                problems.append(
                    f"{where}: its {role} link {target!r} is not defined; add "
                    f'<link name="{target}"/> or fix the name'
                )
        origin = joint.find("origin")
        if origin is not None:
            for key in ("xyz", "rpy"):
                if origin.get(key) is not None:
                    why = _number_problem(origin.get(key), f"<origin {key}>", "m or rad", 3)
                    if why:
                        problems.append(f"{where}: {why}")
        if jtype in _ONE_DOF:
            _check_axis(joint, where, problems)
        _check_limit(joint, jtype, where, problems)
        dynamics = joint.find("dynamics")
        if dynamics is not None:
            for key, unit in (("damping", "N.m.s/rad"), ("friction", "N.m")):
                raw = dynamics.get(key)
                if raw is None:
                    continue
                why = _number_problem(raw, f"<dynamics {key}>", unit)
                if why:
                    problems.append(f"{where}: {why}")
                elif float(raw) < 0:
                    problems.append(
                        f"{where}: <dynamics {key}={raw!r}> is negative; friction dissipates, so "
                        f"it must be >= 0 [{unit}]"
                    )
        mimic = joint.find("mimic")
        if mimic is not None:
            leader = mimic.get("joint")
            if not leader or leader not in names:
                problems.append(f"{where}: <mimic joint={leader!r}> names no joint of this file")
            elif leader == name:
                problems.append(f"{where}: <mimic joint={leader!r}> names the joint itself")
            for key in ("multiplier", "offset"):
                if mimic.get(key) is not None:
                    why = _number_problem(mimic.get(key), f"<mimic {key}>",
                                          "1" if key == "multiplier" else "rad or m")
                    if why:
                        problems.append(f"{where}: {why}")
    return joints


@dataclass(frozen=True)
class Mimic:
    """A ``<mimic>`` joint: ``follower = multiplier * leader + offset`` [rad or m]."""

    follower: str
    leader: str
    multiplier: float = 1.0
    offset: float = 0.0


def read_mimics(root: ET.Element, path: str | os.PathLike[str]) -> dict[str, Mimic]:
    """The ``<mimic>`` relations of a URDF checked by :func:`validate_urdf_file`, by follower.

    Fixed joints that carry a ``<mimic>`` are left out (they do not move). A loop of followers
    (a mimics b, b mimics a) raises :class:`ModelError`.
    """
    out: dict[str, Mimic] = {}
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is None or joint.get("type") not in _ONE_DOF:
            continue
        name = str(joint.get("name"))
        out[name] = Mimic(name, str(mimic.get("joint")), float(mimic.get("multiplier", "1")),
                          float(mimic.get("offset", "0")))
    for start in out:
        seen = [start]
        while seen[-1] in out:
            nxt = out[seen[-1]].leader
            if nxt in seen:
                raise ModelError(
                    f"{path}: mimic joints {' -> '.join(seen + [nxt])} follow each other in a "
                    "loop; give the group one leader without <mimic>"
                )
            seen.append(nxt)
    return out


def _check_axis(joint: ET.Element, where: str, problems: list[str]) -> None:
    axis = joint.find("axis")
    if axis is None or axis.get("xyz") is None:
        return  # the URDF default, (1, 0, 0)
    raw = axis.get("xyz")
    why = _number_problem(raw, "<axis xyz>", "unit vector", 3)
    if why:
        problems.append(f"{where}: {why}")
        return
    xyz = np.array(_numbers(raw), dtype=float)
    norm = float(np.linalg.norm(xyz))
    if not norm > 1e-9:
        problems.append(
            f"{where}: <axis xyz={raw!r}> is a zero vector (Pinocchio would then return NaN "
            'accelerations); give the direction the joint turns or slides about, e.g. "0 0 1"'
        )
    elif not np.isfinite(float(np.sum(xyz * xyz))):
        # Pinocchio normalizes by the square root of the squared norm, which overflows to inf
        unit = xyz / float(np.max(np.abs(xyz)))
        unit = unit / float(np.linalg.norm(unit))
        problems.append(
            f"{where}: <axis xyz={raw!r}> is too large to normalize (Pinocchio would turn it "
            f'into a zero vector); give it as a unit vector, "{" ".join(f"{c:.6g}" for c in unit)}"'
        )


def _check_limit(joint: ET.Element, jtype: str, where: str, problems: list[str]) -> None:
    limit = joint.find("limit")
    unit = "m" if jtype == "prismatic" else "rad"
    speed = "m/s" if jtype == "prismatic" else "rad/s"
    force = "N" if jtype == "prismatic" else "N.m"
    if limit is None:
        if jtype in ("revolute", "prismatic"):
            # a continuous joint turns without limits; nothing slides without them
            other = " (or make the joint continuous)" if jtype == "revolute" else ""
            problems.append(
                f"{where}: a {jtype} joint needs <limit lower= upper= effort= velocity=> "
                f"[{unit}, {unit}, {force}, {speed}]; add it{other}"
            )
        return
    vals: dict[str, float] = {}
    for key, u in (("lower", unit), ("upper", unit), ("effort", force), ("velocity", speed)):
        raw = limit.get(key)
        if raw is None:
            if key in ("effort", "velocity"):
                problems.append(f"{where}: <limit> has no {key}= [{u}]; the URDF requires it")
            continue
        why = _number_problem(raw, f"<limit {key}>", u)
        if why:
            problems.append(f"{where}: {why}")
            continue
        vals[key] = float(raw)
    for key, u in (("effort", force), ("velocity", speed)):
        if key in vals and vals[key] < 0:
            problems.append(
                f"{where}: <limit {key}={vals[key]:g}> is negative; it must be > 0 [{u}]"
            )
    if jtype not in ("revolute", "prismatic"):
        return
    has_lo, has_hi = limit.get("lower") is not None, limit.get("upper") is not None
    lo, hi = vals.get("lower", 0.0), vals.get("upper", 0.0)
    if not has_lo and not has_hi:
        other = " (or make the joint continuous)" if jtype == "revolute" else ""
        problems.append(
            f"{where}: <limit> has no lower= or upper=, so the URDF range is [0, 0] {unit} and the "
            f"joint cannot move; give both [{unit}]{other}"
        )
    elif ("lower" in vals or not has_lo) and ("upper" in vals or not has_hi):
        if lo > hi:
            problems.append(
                f"{where}: lower limit {lo:g} > upper limit {hi:g} [{unit}]; swap them"
                + ("" if has_lo and has_hi else f" (a missing bound counts as 0 {unit})")
            )
        elif lo == hi:
            problems.append(
                f"{where}: lower limit = upper limit = {lo:g} {unit}: the joint cannot move; "
                "widen the range, make it fixed, or lock it (locked_joints=)"
            )


def _check_tree(
    doc: _Document,
    links: dict[str, ET.Element],
    joints: dict[str, ET.Element],
    problems: list[str],
) -> set[str]:
    """Every link but one root is the child of exactly one joint, and no joint closes a loop.

    Returns the links welded to the root link (through fixed joints only).
    """
    parent_of: dict[str, str] = {}  # child link -> joint
    children: dict[str, list[tuple[str, str]]] = {}  # parent link -> [(joint, child)]
    for jname, joint in joints.items():
        parent = joint.find("parent").get("link")  # type: ignore[union-attr]
        child = joint.find("child").get("link")  # type: ignore[union-attr]
        if parent == child:
            problems.append(f"{doc.where(joint)}: its parent and child are the same link {child!r}")
            continue
        if child in parent_of:
            problems.append(
                f"{doc.where(joint)}: link {child!r} is already the child of joint "
                f"{parent_of[child]!r}; a URDF is a tree (each link has one parent joint, closed "
                "chains are not supported)"
            )
            continue
        parent_of[child] = jname
        children.setdefault(parent, []).append((jname, child))
    if problems:
        return set()
    roots = [name for name in links if name not in parent_of]
    if len(roots) > 1:
        problems.append(
            f"{doc.path}: {len(roots)} root links ({', '.join(map(repr, roots))}); all links must "
            "form one tree: connect the extra ones with a joint or remove them"
        )
        return set()
    reached = set(roots)
    stack = list(roots)
    while stack:
        for _, child in children.get(stack.pop(), []):
            if child not in reached:
                reached.add(child)
                stack.append(child)
    loop = [parent_of[name] for name in links if name not in reached]
    if loop:
        problems.append(
            f"{doc.path}: joints {', '.join(map(repr, sorted(loop)))} form a closed loop (no link "
            "of it is reached from a root link); a URDF is a tree"
        )
        return set()
    welded = set(roots)
    stack = list(roots)
    while stack:
        for jname, child in children.get(stack.pop(), []):
            if joints[jname].get("type") == "fixed":
                welded.add(child)
                stack.append(child)
    return welded


def mesh_file(uri: str, search: list[str]) -> Path | None:
    """The file a URDF ``<mesh filename>`` names, found as Pinocchio finds it
    (``retrieveResourcePath``): ``package://P/rest`` and relative paths under a folder of
    ``search``, ``file://`` and absolute paths as they are; None when it does not exist."""
    if "://" in uri:
        scheme, rest = uri.split("://", 1)
        if scheme == "file":
            candidates = [Path(rest)]
        elif scheme in ("package", "model"):
            candidates = [Path(f"{d}/{rest}") for d in search]  # as Pinocchio joins them
        else:
            return None
    elif Path(uri).is_absolute():
        candidates = [Path(uri)]
    else:
        candidates = [Path(f"{d}/{uri}") for d in search]
    return next((c for c in candidates if c.is_file()), None)


def check_visual_meshes(path: str | os.PathLike[str], search: list[str]) -> None:
    """Every ``<visual>`` mesh of the URDF at ``path`` exists (searched as :func:`mesh_file`
    does), else :class:`ModelError` listing each missing one with its link, line and fix."""
    doc = _parse(Path(path))
    problems = []
    for link in doc.root.findall("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            uri = mesh.get("filename") if mesh is not None else None
            if uri is None or mesh_file(uri, search) is not None:
                continue
            if uri.startswith(("package://", "model://")):
                package = uri.split("://", 1)[1].lstrip("/").split("/", 1)[0]
                fix = (f"no folder searched holds {uri.split('://', 1)[1]!r} (searched: "
                       f"{', '.join(search) or 'none'}); pass the folder that holds package "
                       f"{package!r} with package_dirs=[...] (CLI: --package-dir)")
            elif "://" in uri and not uri.startswith("file://"):
                fix = "only package://, file:// and plain paths are read; give the file's path"
            elif "://" in uri or Path(uri).is_absolute():
                fix = "no such file; fix the filename"
            else:
                fix = (f"no such file under the folders searched ({', '.join(search)}); fix "
                       "the filename or pass its folder with package_dirs=[...] (CLI: "
                       "--package-dir)")
            problems.append(f"{doc.where(link)}: visual mesh {uri!r}: {fix}")
    _raise(problems)


# ----------------------------------------------------------------------------------------------
# Pinocchio's parser, its notes captured


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2; yield the list that receives its lines."""
    lines: list[str] = []
    with contextlib.suppress(Exception):
        sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to capture
        yield lines
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(tmp.read().decode("utf-8", "replace").splitlines())


def _parser_notes(lines: list[str]) -> list[str]:
    """urdfdom's error lines without the ``at line N in file.cpp`` trailers."""
    notes = []
    for line in lines:
        text = line.strip()
        if not text or text.startswith("at line"):
            continue
        text = re.sub(r"^(Error|Warning):\s*", "", text)
        if text not in notes:
            notes.append(text)
    return notes


def build_model(path: str | os.PathLike[str]) -> pin.Model:
    """``pinocchio.buildModelFromUrdf`` with its C++ messages turned into a :class:`ModelError`.

    urdfdom prints parse errors on the C++ standard error; some (a malformed ``<inertial>``) it
    then ignores and returns a model anyway. Both cases raise here, the parser's notes in the
    message, so nothing is loaded silently and nothing but the error reaches the terminal.
    """
    p = Path(path)
    failure: Exception | None = None
    model = None
    with _captured_stderr() as lines:
        try:
            model = pin.buildModelFromUrdf(str(p))
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with its parser text
            failure = exc
    notes = [n for n in _parser_notes(lines) if "not initialized correctly" not in n]
    if failure is not None or model is None:
        detail = "; ".join(notes) or str(failure)
        raise ModelError(f"{p}: Pinocchio's URDF parser rejected the file: {detail}") from failure
    if any(line.lstrip().startswith("Error") for line in lines):
        raise ModelError(
            f"{p}: Pinocchio's URDF parser reported problems it would skip over: "
            f"{'; '.join(notes)}; fix the file"
        )
    return model


# ----------------------------------------------------------------------------------------------
# Layer 2: the built model


def validate_model(robot: Robot) -> None:
    """Reject a robot that is physically impossible or gives a singular mass matrix.

    Raises :class:`ModelError` listing every problem found, one per line.
    """
    with np.errstate(all="ignore"):  # huge numbers overflow; the checks say so in words
        _validate_model(robot)


def _validate_model(robot: Robot) -> None:
    problems: list[str] = []
    model = robot.model
    src = robot.source
    for jid in range(1, model.njoints):
        # model.inertias holds each joint's body inertia, fixed child links merged into it
        body = model.inertias[jid]
        why = _inertia_problem(float(body.mass), np.asarray(body.inertia))
        if why is None and not np.all(np.isfinite(body.lever)):
            why = "the centre of mass is not finite"
        elif why is None and float(np.linalg.norm(body.lever)) > MAX_LENGTH:
            why = (f"its centre of mass is {float(np.linalg.norm(body.lever)):.4g} m from the "
                   f"joint, beyond {MAX_LENGTH:g} m; check the length and its unit [m]")
        if why:
            problems.append(f"{src}: the body moved by joint {model.names[jid]!r}: {why}")
        placement = model.jointPlacements[jid]
        if not (
            np.all(np.isfinite(placement.translation)) and np.all(np.isfinite(placement.rotation))
        ):
            problems.append(f"{src}: joint {model.names[jid]!r}: its placement is not finite")
        elif model.parents[jid] > 0 and float(np.linalg.norm(placement.translation)) > MAX_LENGTH:
            problems.append(
                f"{src}: joint {model.names[jid]!r} is "
                f"{float(np.linalg.norm(placement.translation)):.4g} m from joint "
                f"{model.names[model.parents[jid]]!r}, beyond {MAX_LENGTH:g} m; check the length "
                "and its unit [m]")
    _check_axes(robot, problems)
    _check_joint_vectors(robot, problems)
    if not problems:
        _check_mass_matrix(robot, problems)
    _raise(problems)


def _check_axes(robot: Robot, problems: list[str]) -> None:
    """Each joint's motion subspace, in the joint's own frame, is a finite unit axis."""
    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    for jid in range(1, model.njoints):
        S = np.asarray(data.joints[jid].S).reshape(6, -1)  # [linear; angular] per coordinate
        for col in S.T:
            ang, lin = float(np.linalg.norm(col[3:])), float(np.linalg.norm(col[:3]))
            size = ang if ang > 1e-12 else lin  # a revolute axis, else a prismatic one
            if not (np.isfinite(ang) and np.isfinite(lin)) or abs(size - 1.0) > 1e-6:
                problems.append(
                    f"{robot.source}: joint {model.names[jid]!r}: its axis has norm {size:.6g}; it "
                    "must be a finite unit vector"
                )


def _check_joint_vectors(robot: Robot, problems: list[str]) -> None:
    n = robot.nv
    vectors = {
        "effort limit tau_M [N.m]": robot.effort_limit,
        "viscous friction F_v [N.m.s/rad]": robot.friction,
        "lower position limit [rad]": robot.lower,
        "upper position limit [rad]": robot.upper,
        "velocity limit [rad/s]": robot.velocity_limit,
    }
    for what, vec in vectors.items():
        if np.shape(vec) != (n,):
            problems.append(f"{robot.source}: {what} has shape {np.shape(vec)}, expected ({n},)")
    if problems:
        return
    revolute = robot.revolute
    for i, j in enumerate(robot.joint_names):
        where = f"{robot.source}: joint {j!r}"
        unit, speed = ("rad", "rad/s") if revolute[i] else ("m", "m/s")
        tau = robot.effort_limit[i]
        if not (np.isfinite(tau) and tau > 0):
            problems.append(
                f"{where}: effort limit {tau:g} N.m must be finite and > 0; set <limit effort> or "
                "pass effort_limit="
            )
        fv = robot.friction[i]
        if not (np.isfinite(fv) and fv >= 0):
            problems.append(
                f"{where}: viscous friction {fv:g} N.m.s/rad must be finite and >= 0; set "
                "<dynamics damping> or pass friction="
            )
        lo, hi = robot.lower[i], robot.upper[i]
        if np.isnan(lo) or np.isnan(hi):
            problems.append(f"{where}: position limits [{lo}, {hi}] are not numbers [{unit}]")
        elif lo > hi:
            problems.append(f"{where}: lower limit {lo:g} > upper limit {hi:g} [{unit}]; swap them")
        elif lo == hi:
            problems.append(
                f"{where}: lower limit = upper limit = {lo:g} {unit}: the joint cannot move; "
                "widen the range, or lock it (locked_joints=)"
            )
        vel = robot.velocity_limit[i]
        if not vel > 0:
            problems.append(
                f"{where}: velocity limit {vel:g} {speed} must be > 0; set <limit velocity>"
            )


def _check_mass_matrix(robot: Robot, problems: list[str]) -> None:
    """At q = 0 and two random configurations: M(q) symmetric positive definite, and ABA and RNEA
    finite at the velocity and effort limits (huge masses or lengths overflow there)."""
    model = robot.model
    data = model.createData()
    n = robot.nv
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    speed = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, 10.0)
    effort = np.where(np.isfinite(robot.effort_limit), robot.effort_limit, 1.0)
    rng = np.random.default_rng(0)
    for k in range(3):
        theta = np.clip(np.zeros(n), lo, hi) if k == 0 else rng.uniform(lo, hi)
        q = robot.configuration(theta)
        at = f"at theta = {_fmt(theta)} rad"
        with np.errstate(all="ignore"):
            M = np.array(pin.crba(model, data, q)).reshape(n, n)
            M = np.triu(M) + np.triu(M, 1).T
            eig = _eigvalsh_scaled(M)
            if eig is None:
                problems.append(
                    f"{robot.source}: the mass matrix {at} is not finite (a mass, inertia or "
                    "length too large)"
                )
                return
            if eig[0] <= 1e-10 * max(float(eig[-1]), 0.0) or eig[0] <= 0.0:
                null = np.linalg.eigh(M / (float(np.max(np.abs(M))) or 1.0))[1][:, 0]
                problems.append(
                    f"{robot.source}: the mass matrix {at} is singular: "
                    + _singular_culprit(robot, M, null)
                )
                return
            # the plant of Eq. (1), viscous and dry friction included (as the simulators apply it)
            acc = [
                pin.aba(model, data, q, s * speed, s * effort - plant_friction(robot, s * speed))
                for s in (0.0, 1.0, -1.0)
            ]
            torque = pin.rnea(model, data, q, speed, np.ones(n)) + plant_friction(robot, speed)
        if not (np.all(np.isfinite(acc)) and np.all(np.isfinite(torque))):
            problems.append(
                f"{robot.source}: the dynamics {at} are not finite at the velocity and effort "
                "limits (a mass, inertia, length or friction too large)"
            )
            return


def _singular_culprit(robot: Robot, M: np.ndarray, null: np.ndarray) -> str:
    """Name the joint(s) along the null direction of a singular M."""
    diag = np.diag(M)
    empty = [robot.joint_names[i] for i in range(robot.nv) if diag[i] <= MIN_JOINT_INERTIA]
    if not empty and float(np.min(diag)) <= 1e-10 * float(np.max(diag)):
        lo, hi = int(np.argmin(diag)), int(np.argmax(diag))
        return (
            f"it is too ill-conditioned to invert: joint {robot.joint_names[lo]!r} sees "
            f"{diag[lo]:.3g} kg.m^2 but joint {robot.joint_names[hi]!r} {diag[hi]:.3g} kg.m^2; "
            "check the masses, inertias and lengths (and their units)"
        )
    if empty:
        j = empty[-1]
        return (
            f"joint {j!r} moves no mass or inertia (a massless leaf link, or all its mass on the "
            "axis); give the links it carries an <inertial> with mass > 0 and inertia about the "
            "axis"
        )
    big = np.abs(null) >= 0.3 * float(np.max(np.abs(null)))
    names = [robot.joint_names[i] for i in np.flatnonzero(big)]
    return (
        f"joints {', '.join(map(repr, names))} move the same inertia (their combined motion "
        "moves no mass, e.g. parallel axes through a massless link); give the links between "
        "them mass and inertia"
    )
