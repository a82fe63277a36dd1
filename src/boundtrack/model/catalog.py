"""Robots by name: the arm boundtrack ships and the fixed-base arms of example-robot-data.

:data:`ARMS` lists the arms known to work with boundtrack (each loads, validates, and tracks its
default trajectory within its effort limits; ``tests/test_catalog.py`` and
``tests/test_any_arm.py`` check it). Every arm is loaded by boundtrack's own
:func:`~boundtrack.model.load.load_urdf`, so effort limits, friction and the physical checks
apply the
same way as for a user's URDF.

example-robot-data's robot files are found through its Python loaders
(``example-robot-data-loaders``, imported as ``example_robot_data``): ``getModelPath`` gives the
folder holding ``<package>/<subpath>/<file>.urdf``, and the folder two levels up resolves the
``package://example-robot-data/robots/...`` mesh paths. Other example-robot-data names load too when
their model is a fixed-base one; names whose loader adds a floating base (legged robots, humanoids,
drones) are rejected.

Mobile manipulators (arms on a wheeled base: tiago, tiago_no_hand, tiago_pro, tiago_dual) load
with their base locked: the URDF's root stays fixed, and every joint that is not the arm's is
locked by default, decided from the joint names (:func:`non_arm_joints`). A robot is a mobile
manipulator when its URDF has a joint named for a wheel, caster or suspension. On such a robot a
joint is locked when a word of its name (split at ``_``, digits and case changes) is one of
:data:`NON_ARM_WORDS`: the base's wheel, caster and suspension joints, the torso lift, the head
(and a tilting laser), the hand or gripper. The arm is what is left (tiago: arm_1_joint ...
arm_7_joint). Each locked joint is held at 0 clipped into its position limits [rad or m] and
listed as locked with the word that locked it; mimic followers are held with their leader.
Passing ``locked_joints=`` (TOML ``[robot] locked_joints``) replaces these defaults.

Friction: the UR URDFs give ``<dynamics damping="0.0">`` and the Panda's is 0.003 N.m.s/rad, so
F_v is (close to) 0 for them unless ``friction=...`` is passed.
"""

from __future__ import annotations

import inspect
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import example_robot_data
import numpy as np
import pinocchio as pin

from ..errors import BoundtrackError, InputError, ModelError, UnknownNameError, closest
from ..registry import Registry
from .load import load_urdf
from .robot import SHIPPED_MODELS, Robot, model_path


@dataclass(frozen=True)
class ArmEntry:
    """One arm known to work: where its URDF lives and how it is loaded by default.

    ``urdf`` is a shipped model name (``source == "boundtrack"``) or a path inside
    example-robot-data's ``robots`` folder. ``locked_joints`` are fixed by default through
    Pinocchio's reduced model ({joint: value [rad or m]}); ``srdf`` and ``posture`` name a
    reference posture used as the arm's home (the centre of its default trajectory).
    """

    name: str
    description: str
    source: str
    urdf: str
    locked_joints: dict[str, float] = field(default_factory=dict)
    srdf: str | None = None
    posture: str | None = None


def _check_arm(name: str, entry: ArmEntry) -> None:
    if not isinstance(entry, ArmEntry) or entry.name != name:
        raise ModelError(f"arm {name!r}: register an ArmEntry whose name is {name!r}")


#: The arms known to work, by name (``boundtrack robots`` lists them).
ARMS: Registry[ArmEntry] = Registry(
    "arm",
    ((a.name, a) for a in (
        ArmEntry(
            "direct_drive_2dof", "the paper's 2-DOF direct-drive arm (Liu & Zhu 2009)",
            "boundtrack", "direct_drive_2dof",
        ),
        ArmEntry("ur5", "Universal Robots UR5", "example-robot-data",
                 "ur_description/urdf/ur5_robot.urdf"),
        ArmEntry("ur5_limited", "UR5 with joint ranges of +-pi", "example-robot-data",
                 "ur_description/urdf/ur5_joint_limited_robot.urdf"),
        ArmEntry("ur10", "Universal Robots UR10", "example-robot-data",
                 "ur_description/urdf/ur10_robot.urdf"),
        # example-robot-data 5.0.0 maps the name "ur3" to its UR5 loader: the UR3's own file
        ArmEntry("ur3", "Universal Robots UR3", "example-robot-data",
                 "ur_description/urdf/ur3_robot.urdf"),
        ArmEntry(
            "panda", "Franka Emika Panda, fingers locked closed", "example-robot-data",
            "panda_description/urdf/panda.urdf",
            locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
            srdf="panda_description/srdf/panda.srdf", posture="default",
        ),
        ArmEntry(
            "kinova", "Kinova Jaco2 (j2s6s200), three continuous joints", "example-robot-data",
            "kinova_description/robots/kinova.urdf",
            srdf="kinova_description/srdf/kinova.srdf", posture="arm_up",
        ),
        ArmEntry(
            "xarm7", "UFACTORY xArm7", "example-robot-data", "xarm_description/urdf/xarm7.urdf",
            srdf="xarm_description/srdf/xarm7.srdf", posture="home",
        ),
        ArmEntry(
            "z1", "Unitree Z1, gripper locked", "example-robot-data",
            "z1_description/urdf/z1.urdf", locked_joints={"jointGripper": 0.0},
            srdf="z1_description/srdf/z1.srdf", posture="home",
        ),
        # the SO-ARM desk arms: example-robot-data's loaders add a free flyer, their URDFs are
        # fixed-base (the base link is the root)
        ArmEntry(
            "so100", "SO-ARM100 desk arm, gripper locked", "example-robot-data",
            "so_arm_description/urdf/so100.urdf", locked_joints={"gripper": 0.0},
        ),
        ArmEntry(
            "so101", "SO-ARM101 desk arm, gripper locked", "example-robot-data",
            "so_arm_description/urdf/so101.urdf", locked_joints={"gripper": 0.0},
        ),
        ArmEntry("ur3_limited", "UR3 with joint ranges of +-pi", "example-robot-data",
                 "ur_description/urdf/ur3_joint_limited_robot.urdf"),
        ArmEntry("ur3_gripper", "UR3 with a fixed gripper", "example-robot-data",
                 "ur_description/urdf/ur3_gripper.urdf"),
        ArmEntry("ur5_gripper", "UR5 with a fixed gripper", "example-robot-data",
                 "ur_description/urdf/ur5_gripper.urdf"),
        ArmEntry("ur10_limited", "UR10 with joint ranges of +-pi", "example-robot-data",
                 "ur_description/urdf/ur10_joint_limited_robot.urdf"),
        ArmEntry(
            "panda_collision", "Panda with collision shapes, fingers held (mimic)",
            "example-robot-data", "panda_description/urdf/panda_collision.urdf",
            srdf="panda_description/srdf/panda.srdf", posture="default",
        ),
        ArmEntry("asr_twodof", "ASR two-link planar arm", "example-robot-data",
                 "asr_twodof_description/urdf/TwoDofs.urdf"),
        ArmEntry("finger_edu", "TriFinger edu finger, three joints", "example-robot-data",
                 "finger_edu_description/robots/finger_edu.urdf"),
        # mobile manipulators: base, torso, head and hand locked (non_arm_joints)
        ArmEntry("tiago", "PAL TIAGo's arm, base, torso, head and hand locked",
                 "example-robot-data", "tiago_description/robots/tiago.urdf"),
        ArmEntry("tiago_pro", "PAL TIAGo Pro's two arms, base, torso, head and grippers locked",
                 "example-robot-data", "tiago_pro_description/robots/tiago_pro.urdf"),
        ArmEntry("tiago_dual", "PAL TIAGo++'s two arms, base, torso, head and hands locked",
                 "example-robot-data", "tiago_description/robots/tiago_dual.urdf"),
    )),
    check=_check_arm,
)


def erd_robots_dir(subpath: str) -> Path:
    """The example-robot-data ``robots`` folder that holds ``subpath`` (its ``..`` folded away,
    so messages name the file plainly)."""
    try:
        return Path(os.path.normpath(example_robot_data.getModelPath(subpath)))
    except OSError as exc:
        raise ModelError(
            f"example-robot-data does not hold {subpath} ({exc}); reinstall "
            "example-robot-data-loaders==5.0.0"
        ) from exc


#: Joint-name words that mark a mobile base: a URDF with such a joint is a mobile manipulator.
BASE_WORDS = ("wheel", "caster", "suspension")
#: Joint-name words of a mobile manipulator's joints that are not its arm's (locked by default).
NON_ARM_WORDS = (*BASE_WORDS, "torso", "head", "laser", "hand", "gripper")


def _name_words(joint: str) -> set[str]:
    """The words of a joint name: split at case changes, then at anything but letters
    (``wheel_front_left_joint`` and ``wheelFrontLeft2`` both hold ``wheel``)."""
    spaced = re.sub(r"([a-z])([A-Z])", r"\1_\2", joint)
    return {w for w in re.split(r"[^a-z]+", spaced.lower()) if w}


def _rest(joint: ET.Element) -> float:
    """0 clipped into a URDF joint's position limits [rad or m] (0 for continuous joints)."""
    limit = joint.find("limit")
    if joint.get("type") == "continuous" or limit is None:
        return 0.0
    lo, hi = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
    return float(min(max(0.0, lo), hi))


def non_arm_joints(urdf: str | os.PathLike[str]) -> dict[str, str]:
    """{joint: why} of the joints a mobile manipulator's URDF names as not its arm's.

    Empty unless the robot is a mobile manipulator: some joint's name holds a word of
    :data:`BASE_WORDS`. Then every moving joint whose name holds a word of
    :data:`NON_ARM_WORDS` is listed (mimic followers excepted: they are held with their
    leader), e.g. ``{"wheel_left_joint": "wheel: not part of the arm"}``.
    """
    joints = [j for j in ET.parse(urdf).getroot().findall("joint")
              if j.get("type") in ("revolute", "continuous", "prismatic")]
    words = {str(j.get("name")): _name_words(str(j.get("name"))) for j in joints}
    if not any(w & set(BASE_WORDS) for w in words.values()):
        return {}
    out = {}
    for j in joints:
        name = str(j.get("name"))
        hit = [w for w in NON_ARM_WORDS if w in words[name]]
        if hit and j.find("mimic") is None:
            out[name] = f"{hit[0]}: not part of the arm"
    return out


def _default_locks(urdf: Path, entry: ArmEntry | None) -> tuple[dict[str, float], dict[str, str]]:
    """(locked joints {joint: value [rad or m]}, why) a name loads with by default: its catalog
    entry's, and a mobile manipulator's non-arm joints (:func:`non_arm_joints`) at rest."""
    locked = dict(entry.locked_joints) if entry is not None else {}
    try:
        reasons = non_arm_joints(urdf)
        rest = {str(j.get("name")): _rest(j) for j in ET.parse(urdf).getroot().findall("joint")}
    except (ET.ParseError, ValueError):  # an unreadable file: load_urdf says what is wrong
        return locked, {}
    reasons = {j: why for j, why in reasons.items() if j not in locked}
    locked.update({j: rest[j] for j in reasons})
    return locked, reasons


def _erd_loader_urdf(name: str) -> tuple[str, bool]:
    """(subpath of the URDF, floating base?) of an example-robot-data loader name.

    A name whose loader is also another name's (example-robot-data 5.0.0 gives ``ur3`` the UR5
    loader) is refused unless the loader's file carries the name, since which arm it means is
    then unclear."""
    loaders = example_robot_data.robots_loader.ROBOTS
    if name not in loaders:
        raise KeyError(name)
    cls = loaders[name]
    twins = sorted(n for n, c in loaders.items() if c is cls and n != name)
    filename = str(getattr(cls, "urdf_filename", ""))
    if twins and not filename.startswith(name):
        raise ModelError(
            f"example-robot-data maps {name!r} to the same loader as {', '.join(twins)} (file "
            f"{filename}), which is not the {name!r} arm; give the path of its .urdf file "
            f"instead (known arms: {', '.join(known_names())})"
        )
    if not getattr(cls, "urdf_filename", ""):
        raise ModelError(
            f"example-robot-data's {name!r} is described by SDF, not URDF; boundtrack loads URDF"
        )
    sub = os.path.join(cls.path, cls.urdf_subpath, cls.urdf_filename)
    return sub, bool(getattr(cls, "free_flyer", False))


def _home(robot: Robot, srdf: Path, posture: str, full_urdf: Path) -> np.ndarray | None:
    """The SRDF posture ``posture`` mapped to the (possibly reduced) robot's joint angles."""
    full = pin.buildModelFromUrdf(str(full_urdf))
    try:
        pin.loadReferenceConfigurations(full, str(srdf), False)
        q = np.array(full.referenceConfigurations[posture])
    except Exception:  # a missing or unreadable SRDF posture: no home
        return None
    out = np.empty(robot.nv)
    for i, jname in enumerate(robot.joint_names):
        jm = full.joints[full.getJointId(jname)]
        if jm.nq == 2:
            out[i] = np.arctan2(q[jm.idx_q + 1], q[jm.idx_q])
        else:
            out[i] = q[jm.idx_q]
    return out


def _is_path(p: Path, text: str) -> bool:
    """True when ``text`` names a URDF file rather than an arm: it ends in ``.urdf`` or holds a
    folder separator. A bare name (``ur5``) is a catalog or example-robot-data name even if a
    file or folder of that name is in the working folder (``./ur5`` names the folder)."""
    if p.suffix.lower() == ".urdf":
        return True
    return os.sep in text or "/" in text


def known_names() -> list[str]:
    """Names :func:`resolve` accepts besides paths: the catalog's arms."""
    return sorted(set(ARMS) | set(SHIPPED_MODELS))


def _locate(text: str) -> tuple[Path, str | None, ArmEntry | None, Path | None]:
    """Where the URDF of a name or path is: (file, the name it loads under or None for a path,
    the catalog entry of an example-robot-data arm, that arm's example-robot-data folder).

    Unknown names and floating-base example-robot-data models raise here, for every caller."""
    if not text.strip():  # not the current folder, which Path("") would be
        raise UnknownNameError("robot", text, known_names(), "Give one of these names or the "
                               "path of a .urdf file (boundtrack robots lists the names)")
    entry = ARMS.get(text, None)
    if entry is not None and entry.source == "boundtrack":
        return model_path(entry.urdf), text, None, None
    if text in SHIPPED_MODELS:
        return model_path(text), text, None, None
    p = Path(text)
    if _is_path(p, text):
        return p, None, None, None
    if entry is not None:
        sub, floating = entry.urdf, False
    else:
        try:
            sub, floating = _erd_loader_urdf(text)
        except KeyError:
            if p.exists():  # not a name: a file or folder without .urdf, load_urdf says why
                return p, None, None, None
            raise UnknownNameError(
                "robot", text, known_names(),
                "Give a path to a .urdf file, or one of these names (boundtrack robots lists them)",
            ) from None
        if floating:
            raise ModelError(_floating_message(text, sub))
    root = erd_robots_dir(sub)
    return root / sub, text, entry, root


def _floating_message(name: str, sub: str) -> str:
    """Why example-robot-data's floating-base ``name`` is refused, and the fix: its URDF file
    (``sub``) loaded by path keeps the root link fixed, so its limbs are arms on a fixed stand
    (the legs or a mounted arm, the other joints locked); a file without moving joints has
    nothing to control."""
    text = (f"example-robot-data's {name!r} has a floating base (a mobile, legged or flying "
            "robot); boundtrack controls fixed-base arms")
    path = erd_robots_dir(sub) / sub
    try:
        moving = [str(j.get("name")) for j in ET.parse(path).getroot().iter("joint")
                  if j.get("type") in ("revolute", "continuous", "prismatic")]
    except (OSError, ET.ParseError):
        moving = []
    if moving:
        text += (f". To control its {len(moving)} joints with the base held fixed (a limb as an "
                 f"arm on a fixed stand), give the path of its URDF, which boundtrack loads "
                 f"with the root link fixed: --robot {os.path.normpath(path)} (add --lock "
                 "joint=value for the joints that are not the arm's)")
    else:
        text += "; its URDF has no joint that moves, so there is nothing to control"
    return f"{text}. Known arms: {', '.join(known_names())}"


def urdf_file(name_or_path: str | os.PathLike[str]) -> Path:
    """The URDF file :func:`resolve` reads for ``name_or_path`` (not loaded; unknown names raise
    as :func:`resolve` does). The dynamics are read from it alone: meshes only shape the
    viewer's picture, and a catalog arm's SRDF only gives its home posture."""
    return _locate(str(name_or_path))[0]


def is_robot_name(name_or_path: str | os.PathLike[str]) -> bool:
    """Whether :func:`resolve` reads ``name_or_path`` as an arm's name (the catalog's or
    example-robot-data's), not as a file's path; False for a name it does not know."""
    try:
        return _locate(str(name_or_path))[1] is not None
    except BoundtrackError:
        return False


def default_locks(name_or_path: str | os.PathLike[str]) -> dict[str, float]:
    """The joints {joint: value [rad or m]} :func:`resolve` locks by default for a name or path
    (none for a URDF path or boundtrack's own models)."""
    urdf, _, entry, root = _locate(str(name_or_path))
    return {} if root is None else _default_locks(urdf, entry)[0]


def _check_keywords(kwargs: dict[str, object]) -> None:
    """Refuse keywords :func:`~boundtrack.model.load.load_urdf` does not take, with the closest
    one (``efort_limit``: ``effort_limit``), rather than Python's TypeError from inside."""
    known = [p for p in inspect.signature(load_urdf).parameters if p != "path"]
    for key in kwargs:
        if key not in known:
            guess = closest(key, known)
            raise InputError(f"load_robot has no option {key!r}"
                             + (f"; did you mean {guess!r}?" if guess else "")
                             + f" Its options: {', '.join(known)}")


def resolve(name_or_path: str | os.PathLike[str], **kwargs: object) -> Robot:
    """A :class:`Robot` from a URDF path, a catalog arm name, or an example-robot-data name.

    Keyword arguments are those of :func:`~boundtrack.model.load.load_urdf`. For catalog arms,
    ``locked_joints`` defaults to the arm's (e.g. the Panda's fingers), for mobile manipulators
    to their non-arm joints (module docstring); pass ``locked_joints={}`` to keep every joint
    (mimic followers are held all the same). ``package_dirs`` defaults to example-robot-data's
    folders.
    """
    _check_keywords(kwargs)
    text = str(name_or_path)
    urdf, name, entry, root = _locate(text)
    if root is None:  # boundtrack's own models and paths
        named = {} if name is None else {"name": name}
        return load_urdf(urdf, **named, **kwargs)  # type: ignore[arg-type]
    kw = dict(kwargs)
    reasons: dict[str, str] = {}
    if kw.get("locked_joints") is None:
        kw["locked_joints"], reasons = _default_locks(urdf, entry)
    if kw.get("package_dirs") is None:
        kw["package_dirs"] = [str(root.parent.parent), str(root)]
    robot = load_urdf(urdf, name=text, **kw)  # type: ignore[arg-type]
    robot.lock_reasons = {j: why for j, why in reasons.items() if j in robot.locked_joints}
    if entry is not None and entry.srdf and entry.posture:
        robot.home = _home(robot, root / entry.srdf, entry.posture, urdf)
    return robot


@dataclass(frozen=True)
class ArmInfo:
    """What ``boundtrack robots`` prints for one arm: DOF and per-joint limits (SI units)."""

    name: str
    description: str
    dof: int
    joint_names: list[str]
    effort_limit: np.ndarray
    velocity_limit: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    friction: np.ndarray
    locked_joints: dict[str, float]
    source: str
    #: Each joint's position unit, "rad" or "m" (prismatic): its limits are in N or N.m to match.
    units: list[str] = field(default_factory=list)
    #: ``"joint = value unit (why)"`` per locked joint (mimic followers name their leader).
    locked: list[str] = field(default_factory=list)
    #: Dry (Coulomb) friction F_c per joint [N.m or N].
    coulomb: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: The URDF's mimic joints, all held: {follower: (leader, multiplier, offset)}.
    mimic: dict[str, tuple[str, float, float]] = field(default_factory=dict)
    #: Why a joint is locked where the name rule of :func:`non_arm_joints` locked it.
    lock_reasons: dict[str, str] = field(default_factory=dict)

    @property
    def notes(self) -> str:
        """Friction, mimic and locked joints in a few words (``boundtrack robots``), e.g.
        ``"f_v <= 2 N.m.s/rad, f_c <= 1 N.m; locked: 2 wheel, torso, 2 head"``."""
        rotary = [u != "m" for u in self.units] or [True] * self.dof
        parts = []
        for what, values, units in (("f_v", self.friction, ("N.m.s/rad", "N.s/m")),
                                    ("f_c", self.coulomb, ("N.m", "N"))):
            if values.size and np.any(values > 0):
                i = int(np.argmax(values))
                parts.append(f"{what} <= {values[i]:.3g} {units[0] if rotary[i] else units[1]}")
        text = ", ".join(parts) or "no friction"
        leaders: dict[str, list[str]] = {}
        for follower, m in self.mimic.items():
            leaders.setdefault(m[0], []).append(follower)
        if leaders:
            text += "; mimic: " + ", ".join(
                f"{f[0]} follows {lead}" if len(f) == 1 else f"{len(f)} joints follow {lead}"
                for lead, f in leaders.items())
        by_word: dict[str, int] = {}
        for why in self.lock_reasons.values():
            word = why.split(":", 1)[0]
            by_word[word] = by_word.get(word, 0) + 1
        held = set(self.mimic) | {m[0] for m in self.mimic.values()} | set(self.lock_reasons)
        named = [j for j in self.locked_joints if j not in held]
        counted = [w if n == 1 else f"{n} {w}" for w, n in by_word.items()]
        if named or counted:
            text += "; locked: " + ", ".join(named + counted) + (" joints" if counted else "")
        return text

    @property
    def summary(self) -> str:
        """The description, then :attr:`notes` in brackets."""
        return f"{self.description} [{self.notes}]"


def arm_info(name: str) -> ArmInfo:
    """Load arm ``name`` (a catalog name, or anything :func:`resolve` reads: a URDF path, an
    example-robot-data name) and summarize it; a file that does not load raises as
    :func:`resolve` does, naming the joint or link at fault."""
    entry = ARMS.get(name, None)
    r = resolve(name)
    description = entry.description if entry is not None else f"robot {r.model.name!r}"
    return ArmInfo(
        name=name, description=description, dof=r.nv, joint_names=list(r.joint_names),
        effort_limit=r.effort_limit.copy(), velocity_limit=r.velocity_limit.copy(),
        lower=r.lower.copy(), upper=r.upper.copy(), friction=r.friction.copy(),
        locked_joints=dict(r.locked_joints), source=r.source, units=r.position_units,
        locked=r.locked_labels(), coulomb=np.asarray(r.coulomb, dtype=float).copy(),
        mimic=dict(r.mimic), lock_reasons=dict(r.lock_reasons),
    )


def list_arms() -> list[ArmInfo]:
    """:func:`arm_info` for every arm of :data:`ARMS`, in catalog order."""
    return [arm_info(n) for n in ARMS]


def load_robot(
    name_or_path: str | os.PathLike[str],
    **kwargs: object,
) -> Robot:
    """Load a robot from a URDF path or a known name (``direct_drive_2dof``, ...).

    Keyword arguments are those of :func:`load_urdf`.
    """
    return resolve(name_or_path, **kwargs)
