"""Loading a fixed-base arm from a URDF file (or a Pinocchio model) into a :class:`Robot`.

Mimic joints: a URDF ``<mimic>`` joint (a gripper's second finger, say) moves as ``multiplier *
leader + offset``. Pinocchio can build such a follower into the model (``mimic=True``), but its
forward dynamics (ABA, which the simulators use) refuse mimic joints in pin 4.1, and without
``mimic=True`` the follower is an independent joint that would get its own trajectory and torque.
So :func:`load_urdf` holds each mimic group fixed: the leader at its value in ``locked_joints``
(default: 0 clipped into its limits) and each follower at its mimic value, all listed in
:attr:`Robot.locked_joints` (and the relations in :attr:`Robot.mimic`). That is exact for the
held group; a follower is never actuated on its own.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._checks import check_number
from ..errors import ModelError, closest
from .robot import Robot, as_joint_vector, is_revolute_joint, joint_is_supported
from .validate import (
    Mimic,
    build_model,
    check_visual_meshes,
    read_mimics,
    validate_model,
    validate_urdf_file,
)


def load_urdf(
    path: str | os.PathLike[str],
    *,
    effort_limit: object = None,
    friction: object = None,
    coulomb: object = None,
    locked_joints: dict[str, float] | None = None,
    package_dirs: list[str] | None = None,
    load_visuals: bool = False,
    name: str | None = None,
) -> Robot:
    """Load a fixed-base arm from a URDF file.

    Parameters
    ----------
    effort_limit, friction:
        Override tau_M [N.m or N] and F_v [N.m.s/rad or N.s/m]: a scalar, one value per actuated
        joint, or a {joint: value} mapping. Defaults: the URDF's ``<limit effort>`` and
        ``<dynamics damping>`` (also for joints an ``effort_limit`` mapping leaves out).
    coulomb:
        Override the dry (Coulomb) friction F_c [N.m or N], given the same ways; default the
        URDF's ``<dynamics friction>`` (Pinocchio reads it; its algorithms ignore it, the plant
        of every simulation applies it, see :func:`boundtrack.model.dynamics.friction_torque`).
    locked_joints:
        {joint: value [rad or m]} fixed through Pinocchio's reduced model (e.g. gripper fingers).
        Mimic groups are always held (module docstring): give a leader's value here to choose
        where its group is held.
    package_dirs:
        Folders searched for ``package://`` mesh paths (only used when ``load_visuals``).
    """
    p = Path(path)
    root = validate_urdf_file(p)
    model = build_model(p)  # Pinocchio's parser, its C++ messages turned into a ModelError
    visual = None
    dirs = [str(d) for d in (package_dirs or [])]
    if load_visuals:
        visual = _load_visuals(model, p, dirs + package_roots(p, root))
    mimics = read_mimics(root, p)
    locked = _held_values(model, dict(locked_joints or {}), p)
    if mimics:
        locked = hold_mimic_groups(model, mimics, locked, p)
    _check_held_within_limits(model, locked, mimics, p)
    units = _locked_units(model, locked)
    if locked:
        model, visual = _lock(model, visual, locked, p)
        if model.nv == 0:
            raise ModelError(_all_held_message(p, locked, set(locked_joints or {}), mimics))
    return robot_from_model(
        model,
        name=name or _file_stem_name(model.name, p),
        source=str(p),
        effort_limit=effort_limit,
        friction=friction,
        coulomb=coulomb,
        visual_model=visual,
        package_dirs=dirs,
        locked_joints=locked,
        validate=validate_model,
        mimic={f: (m.leader, m.multiplier, m.offset) for f, m in mimics.items()},
        locked_units=units,
    )


#: Longest robot name [bytes of UTF-8] used as a file name (a file name may have 255 bytes; the
#: name gets suffixes such as "_designed.toml" and a temporary file's prefix and suffix).
MAX_NAME_BYTES = 200


def _file_stem_name(urdf_name: str, path: Path) -> str:
    """The name of a robot loaded from ``path``: the URDF's ``<robot name>``, unless that cannot
    be a file name (commands write ``results/track/<name>.npz``): empty, ``.`` or ``..``, holding a
    folder separator, or longer than :data:`MAX_NAME_BYTES`; then the file's stem."""
    bad = (not urdf_name.strip() or urdf_name in (".", "..") or "/" in urdf_name
           or "\\" in urdf_name or "\0" in urdf_name
           or len(urdf_name.encode("utf-8", "replace")) > MAX_NAME_BYTES)
    return path.stem if bad else urdf_name


def _held_values(model: pin.Model, locked: dict[str, object], path: Path) -> dict[str, float]:
    """``locked`` with each value a finite number [rad or m] as a float, else
    :class:`ModelError` naming the joint (true/false and text are not positions)."""
    def error(message: str) -> ModelError:
        return ModelError(f"{message}; give locked_joints = {{ joint = value }} (CLI --lock "
                          "joint=value)")

    return {joint: check_number(value, f"{path}: locked joint {joint!r}", _unit_of(model, joint),
                                error=error)
            for joint, value in locked.items()}


def _rest_value(model: pin.Model, joint: str) -> float:
    """0 clipped into the joint's position limits [rad or m] (0 for continuous joints)."""
    jm = model.joints[model.getJointId(joint)]
    if jm.nq == 2:
        return 0.0
    lo, hi = float(model.lowerPositionLimit[jm.idx_q]), float(model.upperPositionLimit[jm.idx_q])
    return float(min(max(0.0, lo), hi))


def _unit_of(model: pin.Model, joint: str) -> str:
    if not model.existJointName(joint):
        return "rad or m"
    return "rad" if is_revolute_joint(model.joints[model.getJointId(joint)]) else "m"


def _locked_units(model: pin.Model, locked: dict[str, float]) -> dict[str, str]:
    return {j: _unit_of(model, j) for j in locked}


def hold_mimic_groups(
    model: pin.Model, mimics: dict[str, Mimic], locked: dict[str, float], path: Path
) -> dict[str, float]:
    """``locked`` plus every mimic group held fixed: each group's leader at its value in
    ``locked`` (default: :func:`_rest_value`), each follower at multiplier * leader + offset
    [rad or m]. A follower given a different value in ``locked`` raises :class:`ModelError`."""

    def held(joint: str) -> float:
        if joint in mimics:
            m = mimics[joint]
            return m.multiplier * held(m.leader) + m.offset
        if joint in locked:
            return float(locked[joint])
        if not model.existJointName(joint):
            return 0.0  # a fixed leader stays at its origin
        return _rest_value(model, joint)

    out = dict(locked)
    for follower in mimics:
        top = follower
        while top in mimics:
            top = mimics[top].leader
        if top not in out and model.existJointName(top):
            out[top] = held(top)
    for follower, m in mimics.items():
        want = held(follower)
        if follower in locked and abs(float(locked[follower]) - want) > 1e-9 * max(1.0, abs(want)):
            unit = _unit_of(model, follower)
            raise ModelError(
                f"{path}: joint {follower!r} mimics {m.leader!r} ({follower} = {m.multiplier:g} x "
                f"{m.leader} + {m.offset:g} {unit}), so it is held with its leader: with "
                f"{m.leader!r} at {held(m.leader):g} {_unit_of(model, m.leader)} it sits at "
                f"{want:g} {unit}, not at the {float(locked[follower]):g} {unit} asked in "
                f"locked_joints; leave {follower!r} out of locked_joints and give {m.leader!r} "
                "the value that puts it where you want"
            )
        out[follower] = want
    return out


def _all_held_message(path: Path, locked: dict[str, float], asked: set[str],
                      mimics: dict[str, Mimic]) -> str:
    """Why no joint is left once ``locked`` is held, and the fix: the joints asked in
    locked_joints (``asked``) are to leave out of it; mimic groups held by themselves need their
    ``<mimic>`` removed, since a group is never actuated."""
    text = (f"{path}: every joint is held ({', '.join(locked)}), so the model has no actuated "
            "joint left")
    by_mimic = [j for j in locked if j not in asked]
    if not by_mimic:
        return text + "; leave at least one out of locked_joints (CLI --lock)"
    groups = ", ".join(f"{f!r} mimics {m.leader!r}" for f, m in mimics.items())
    fixes = [f"remove the <mimic> element of {', '.join(map(repr, mimics))} in the URDF to "
             "actuate those joints on their own"]
    if asked:
        fixes.append(f"leave {', '.join(map(repr, sorted(asked)))} out of locked_joints "
                     "(CLI --lock)")
    return (f"{text}: {groups}, and a mimic group is held fixed as a whole (boundtrack never "
            "actuates a follower on its own, and Pinocchio's forward dynamics do not move it with "
            f"its leader); {', or '.join(fixes)}")


def _check_held_within_limits(
    model: pin.Model, locked: dict[str, float], mimics: dict[str, Mimic], path: Path
) -> None:
    """Every held joint with position limits (not continuous) is held inside them, else
    :class:`ModelError`: a mimic follower names its relation and the leader values (within the
    leader's limits) that put it inside, any other joint the value asked."""
    problems = []
    for joint, value in locked.items():
        if not model.existJointName(joint):
            continue  # _lock says so
        jm = model.joints[model.getJointId(joint)]
        if jm.nq != 1:
            continue
        lo = float(model.lowerPositionLimit[jm.idx_q])
        hi = float(model.upperPositionLimit[jm.idx_q])
        slack = 1e-9 * max(1.0, abs(lo), abs(hi))
        if lo - slack <= value <= hi + slack:
            continue
        unit = _unit_of(model, joint)
        where = f"{path}: joint {joint!r}"
        if joint not in mimics:
            problems.append(
                f"{where} cannot be held at {value:g} {unit}: that is outside its limits "
                f"[{lo:g}, {hi:g}] {unit}; give a value inside them (locked_joints=, CLI --lock)"
            )
            continue
        m = mimics[joint]
        text = (f"{where} mimics {m.leader!r} ({joint} = {m.multiplier:g} x {m.leader} + "
                f"{m.offset:g} {unit}): held with {m.leader!r} at {locked.get(m.leader, 0.0):g} "
                f"{_unit_of(model, m.leader)}, it sits at {value:g} {unit}, outside its limits "
                f"[{lo:g}, {hi:g}] {unit}")
        span = _leader_span(model, m, lo, hi)
        if span is None:
            text += (f"; no value of {m.leader!r} within its limits puts it inside: fix the "
                     "<mimic> multiplier/offset or the limits in the URDF")
        else:
            text += (f"; give {m.leader!r} a value in [{span[0]:g}, {span[1]:g}] "
                     f"{_unit_of(model, m.leader)} (locked_joints=, CLI --lock)")
        problems.append(text)
    if problems:
        raise ModelError("\n".join(problems))


def _leader_span(model: pin.Model, m: Mimic, lo: float, hi: float) -> tuple[float, float] | None:
    """The leader values, within the leader's own limits, that put a follower with limits
    [lo, hi] inside them (None when there are none, or the multiplier is 0)."""
    if m.multiplier == 0.0:
        return None
    a, b = sorted(((lo - m.offset) / m.multiplier, (hi - m.offset) / m.multiplier))
    if model.existJointName(m.leader):
        jm = model.joints[model.getJointId(m.leader)]
        if jm.nq == 1:
            a = max(a, float(model.lowerPositionLimit[jm.idx_q]))
            b = min(b, float(model.upperPositionLimit[jm.idx_q]))
    return (a, b) if a <= b else None


def package_roots(path: Path, root: ET.Element) -> list[str]:
    """Folders of the URDF's own tree that resolve its ``package://NAME/...`` mesh paths: for
    each package NAME, the parent of the nearest enclosing folder called NAME, or the nearest
    enclosing folder that holds a NAME folder (so a URDF inside its package, as
    example-robot-data installs them, shows its meshes without ``package_dirs``)."""
    names = set()
    for mesh in root.iter("mesh"):
        uri = mesh.get("filename") or ""
        if uri.startswith("package://"):
            names.add(uri[len("package://"):].lstrip("/").split("/", 1)[0])
    out: list[str] = []
    here = path.resolve().parent
    for name in sorted(names):
        for folder in (here, *here.parents):
            if folder.name == name or (folder / name).is_dir():
                found = str(folder.parent if folder.name == name else folder)
                if found not in out:
                    out.append(found)
                break
    return out


def _load_visuals(model: pin.Model, path: Path, dirs: list[str]) -> pin.GeometryModel:
    search = list(dirs) + [str(path.parent), str(path.parent.parent)]
    # Pinocchio also searches ROS_PACKAGE_PATH and AMENT_PREFIX_PATH's share folders; a missing
    # mesh is named here, by link and line, rather than by the mesh loader's C++ trace
    env = os.environ
    ros = [d for d in env.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    ros += [f"{d}/share" for d in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if d]
    check_visual_meshes(path, search + ros)
    try:
        return pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL, package_dirs=search)
    except Exception as exc:
        # the mesh loader's message without its C++ location lines
        lines = [ln.strip().removeprefix("message:").strip() for ln in str(exc).splitlines()]
        why = "; ".join(ln for ln in lines if ln and not ln.startswith(
            ("From file:", "in function:", "at line:", "Hint:")))
        raise ModelError(
            f"{path}: visual meshes could not be loaded ({why}); check the mesh files the "
            "URDF's <visual> elements name"
        ) from exc


def _lock(
    model: pin.Model, visual: pin.GeometryModel | None, locked: dict[str, float], path: Path
) -> tuple[pin.Model, pin.GeometryModel | None]:
    q_ref = pin.neutral(model)
    ids = []
    for jname, value in locked.items():
        if not model.existJointName(jname):
            names = [n for n in model.names[1:]]
            fixed = [f.name for f in model.frames if f.type == pin.FrameType.FIXED_JOINT]
            if jname in fixed:
                raise ModelError(
                    f"{path}: cannot lock joint {jname!r}: it is a fixed joint in the URDF, so it "
                    "never moves; leave it out of locked_joints (CLI --lock); joints that move: "
                    f"{', '.join(names)}"
                )
            guess = closest(jname, names)
            raise ModelError(
                f"{path}: cannot lock joint {jname!r}: no such joint; joints: {', '.join(names)}"
                + (f"; did you mean {guess!r}?" if guess else "")
            )
        jid = model.getJointId(jname)
        jm = model.joints[jid]
        if jm.nv != 1:
            raise ModelError(
                f"{path}: cannot lock joint {jname!r}: only 1-DOF joints can be locked"
            )
        if jm.nq == 2:
            q_ref[jm.idx_q], q_ref[jm.idx_q + 1] = np.cos(value), np.sin(value)
        else:
            q_ref[jm.idx_q] = float(value)
        ids.append(jid)
    _rename_clashing_joints(model, ids)
    if visual is None:
        return pin.buildReducedModel(model, ids, q_ref), None
    reduced, reduced_visual = pin.buildReducedModel(model, visual, ids, q_ref)
    return reduced, reduced_visual


def _rename_clashing_joints(model: pin.Model, ids: list[int]) -> None:
    """Rename each joint of ``ids`` that shares its name with a link (the SO-100's "gripper"
    joint and link) to "NAME (joint)": Pinocchio's reduced model looks the locked joint's frame
    up by name and refuses the ambiguity. The joint is locked, so its name is not used again."""
    for jid in ids:
        name = model.names[jid]
        frames = [i for i, f in enumerate(model.frames) if f.name == name]
        if len(frames) < 2:
            continue
        for i in frames:
            frame = model.frames[i]
            if frame.type == pin.FrameType.JOINT:
                frame.name = f"{name} (joint)"
                model.frames[i] = frame
        model.names[jid] = f"{name} (joint)"


def robot_from_model(
    model: pin.Model,
    *,
    name: str,
    source: str,
    effort_limit: object = None,
    friction: object = None,
    coulomb: object = None,
    visual_model: pin.GeometryModel | None = None,
    package_dirs: list[str] | None = None,
    locked_joints: dict[str, float] | None = None,
    validate: object = None,
    mimic: dict[str, tuple[str, float, float]] | None = None,
    locked_units: dict[str, str] | None = None,
) -> Robot:
    """Wrap a Pinocchio model as a :class:`Robot`, reading limits and friction from it."""
    if model.nv == 0:
        raise ModelError(f"{source}: the model has no actuated joint")
    names, continuous, lower, upper = _joints_of(model, source)
    effort = _effort_limits(model, names, source, effort_limit)
    if friction is None:
        fric = np.array(model.damping, dtype=float).copy()
        as_joint_vector(fric, names, f"{source}: <dynamics damping> (viscous friction F_v)",
                         "N.m.s/rad", positive=False)
    else:
        fric = as_joint_vector(
            friction, names, "viscous friction F_v", "N.m.s/rad", positive=False
        )
    if coulomb is None:
        dry = np.array(model.friction, dtype=float).copy()
        as_joint_vector(dry, names, f"{source}: <dynamics friction> (dry friction F_c)",
                        "N.m or N", positive=False)
    else:
        dry = as_joint_vector(coulomb, names, "dry (Coulomb) friction F_c", "N.m or N",
                              positive=False)
    vel = np.array(model.velocityLimit, dtype=float).copy()
    vel[~(vel > 0)] = np.inf  # a zero velocity limit in URDF means "not given"
    robot = Robot(
        model=model,
        name=name,
        source=source,
        effort_limit=effort,
        friction=fric,
        coulomb=dry,
        joint_names=names,
        lower=np.array(lower),
        upper=np.array(upper),
        velocity_limit=vel,
        continuous=np.array(continuous, dtype=bool),
        visual_model=visual_model,
        package_dirs=list(package_dirs or []),
        locked_joints=dict(locked_joints or {}),
        mimic=dict(mimic or {}),
        locked_units=dict(locked_units or {}),
    )
    if callable(validate):
        validate(robot)
    return robot


def _joints_of(
    model: pin.Model, source: str
) -> tuple[list[str], list[bool], list[float], list[float]]:
    """(names, continuous?, lower, upper limits [rad or m]) of the model's joints, each a
    supported 1-DOF joint (else a ModelError saying what it is and what to do)."""
    names: list[str] = []
    continuous: list[bool] = []
    lower: list[float] = []
    upper: list[float] = []
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        jname = model.names[jid]
        ok, cont = joint_is_supported(jm)
        if not ok:
            _unsupported(model, jid, source)
        names.append(jname)
        continuous.append(cont)
        iq = jm.idx_q
        lower.append(-np.inf if cont else float(model.lowerPositionLimit[iq]))
        upper.append(np.inf if cont else float(model.upperPositionLimit[iq]))
    return names, continuous, lower, upper


def _unsupported(model: pin.Model, jid: int, source: str) -> None:
    """Raise the ModelError for a joint boundtrack does not control (mimic, floating, planar,
    ...), naming it and a fix that works: joints with more than one coordinate cannot be locked
    (:func:`_lock`), so the fix is the URDF's own."""
    jm, jname = model.joints[jid], model.names[jid]
    kind = jm.shortname()
    if "Mimic" in kind:
        raise ModelError(
            f"{source}: joint {jname!r} is a Pinocchio mimic joint ({kind}); boundtrack's "
            "forward dynamics (ABA) do not support them: build the model without "
            "mimic=True and lock the mimic group, as load_urdf does"
        )
    fixed = 'make it fixed (type="fixed")'
    if "FreeFlyer" in kind and model.parents[jid] == 0:
        raise ModelError(
            f"{source}: joint {jname!r} is a floating base ({kind}, 6 DOF); boundtrack controls "
            f"fixed-base arms only: {fixed}, or remove it and the link above it so that the "
            "arm's base link is the root"
        )
    what = "floating" if "FreeFlyer" in kind else kind.removeprefix("JointModel").lower()
    split = ("; a planar joint may also be replaced by two prismatic joints and a revolute one "
             "through massless links") if "Planar" in kind else ""
    raise ModelError(
        f"{source}: joint {jname!r} is a {what} joint with {jm.nv} velocity coordinates ({kind}); "
        "boundtrack supports 1-DOF joints (revolute, continuous, prismatic) and locks only "
        f"those: {fixed}{split}"
    )


def _effort_limits(
    model: pin.Model, names: list[str], source: str, effort_limit: object
) -> np.ndarray:
    """tau_M per joint [N.m or N]: the URDF's ``<limit effort>``, or ``effort_limit`` (a
    {joint: value} table leaves the other joints at their URDF limit)."""
    limits = model.upperEffortLimit if hasattr(model, "upperEffortLimit") else model.effortLimit
    effort_urdf = np.array(limits, dtype=float)
    if effort_limit is None:
        ok = np.isfinite(effort_urdf) & (effort_urdf > 0)
        bad = [names[i] for i in range(model.nv) if not ok[i]]
        if bad:
            unit = _effort_unit(model, [model.getJointId(j) for j in bad])
            pairs = ",".join(f"{j}=TAU" for j in bad)
            table = ", ".join(f"{j} = TAU" for j in bad)
            raise ModelError(
                f"{source}: joint(s) {', '.join(bad)} have no positive <limit effort> [{unit}]; "
                f"add it to the URDF, or give it: --effort-limit {pairs} on the command line, "
                f"[robot] effort_limit = {{ {table} }} in an experiment file, effort_limit= in "
                f"Python (TAU: the actuator's limit [{unit}])"
            )
        return effort_urdf.copy()
    if isinstance(effort_limit, dict):  # joints left out keep a valid URDF limit
        urdf = {j: float(x) for j, x in zip(names, effort_urdf) if np.isfinite(x) and x > 0}
        effort_limit = urdf | dict(effort_limit)
    unit = _effort_unit(model, list(range(1, model.njoints)))
    return as_joint_vector(effort_limit, names, "effort limit tau_M", unit)


def _effort_unit(model: pin.Model, joint_ids: list[int]) -> str:
    """The effort unit of these joints: "N.m" (revolute), "N" (prismatic) or "N.m or N"."""
    kinds = {is_revolute_joint(model.joints[j]) for j in joint_ids}
    return "N.m" if kinds == {True} else "N" if kinds == {False} else "N.m or N"
