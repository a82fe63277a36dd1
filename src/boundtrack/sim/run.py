"""A simulated run: time series and metadata, saved to and loaded from ``.npz``."""

from __future__ import annotations

import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.lib.format as npformat

from .._io import atomic_path, existing_file, file_sha256
from ..errors import InputError

if TYPE_CHECKING:
    from ..control.law import TrackingController
    from ..control.trajectories import Trajectory

#: Arrays every saved run holds, with their units.
RUN_ARRAYS = {
    "t": "s",
    "q": "rad",
    "v": "rad/s",
    "q_des": "rad",
    "qd_des": "rad/s",
    "e": "rad",
    "xi": "rad/s",
    "tau": "N.m",
}


@dataclass(repr=False)
class Run:
    """Samples of one closed-loop run on a uniform time grid.

    Shapes: ``t`` (N,) [s], every other array (N, n) for n joints, in joint coordinates: ``q``,
    ``q_des`` and the error ``e`` = q_d - q [rad], ``v``, ``qd_des`` and the filter output ``xi``
    [rad/s], the applied torque ``tau`` [N.m] (m, m/s and N on a prismatic joint:
    ``metadata["joint_units"]``). ``success`` is False when the run stopped early; ``message``
    says why.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    e: np.ndarray
    xi: np.ndarray
    tau: np.ndarray
    metadata: dict[str, object] = field(default_factory=dict)
    success: bool = True
    message: str = ""

    def __post_init__(self) -> None:
        """The arrays as floats, their shapes and the times checked as :func:`load_run` checks
        a file's (a run built by hand that no reader could use, or that would save to a file
        :func:`load_run` refuses, is refused here, naming the array)."""
        for name in RUN_ARRAYS:
            try:
                setattr(self, name, np.asarray(getattr(self, name), dtype=float))
            except (TypeError, ValueError) as exc:
                raise InputError(f"Run: {name} is not an array of numbers ({exc})") from None
        problems = _shape_problems(Path("Run"), {k: getattr(self, k).shape for k in RUN_ARRAYS},
                                   empty=True)
        if problems:
            raise InputError("\n".join(problems))
        if self.t.size:
            _check_times(Path("Run"), self.t)

    @property
    def joint_names(self) -> list[str]:
        return list(self.metadata.get("joint_names", [f"joint{i + 1}" for i in range(self.dof)]))  # type: ignore[arg-type]

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    def __repr__(self) -> str:
        """One line: robot, controller, duration, rate, final error (not every array)."""
        meta = self.metadata
        ctrl = meta.get("controller")
        name = ctrl.get("name", "?") if isinstance(ctrl, dict) else "?"
        mode = meta.get("mode", "?")
        rate = meta.get("rate")
        if rate is None and self.t.size > 1:
            rate = 1.0 / float(self.t[1] - self.t[0])
        units = meta.get("joint_units") or ["rad"] * self.dof
        final = "n/a"
        if self.e.size:
            worst = int(np.argmax(np.abs(self.e[-1])))
            err = abs(float(self.e[-1, worst]))
            final = f"{err:.3g} {units[worst]} ({self.joint_names[worst]})"
        state = "" if self.success else f", stopped: {self.message}"
        return (f"Run(robot={meta.get('robot', '?')!r}, controller={name!r}, {mode}, "
                f"{self.duration:g} s, {self.t.size} samples at {rate or float('nan'):g} Hz, "
                f"max |e(T)| = {final}{state})")

    @property
    def duration(self) -> float:
        """t_end - t_0 [s] (0 for a run stopped before its first sample)."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the run to ``path`` (.npz) atomically; return the path.

        The archive is stored, not deflated: float64 samples of a simulation deflate by ~12 %
        only, for 20 times the time of writing them (~0.07 s for a 10 s run at 1 kHz)."""
        target = Path(path)
        if target.suffix != ".npz":
            raise InputError(f"{target}: a run is saved as .npz; use a name ending in .npz")
        meta = dict(self.metadata, success=self.success, message=self.message, units=RUN_ARRAYS)
        arrays = {k: getattr(self, k) for k in RUN_ARRAYS}
        with atomic_path(target) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, metadata=np.array(json.dumps(meta)), **arrays)
        return target


def setting_metadata(controller: TrackingController, trajectory: Trajectory) -> dict[str, object]:
    """The metadata a simulated run starts with: the controller's robot (name, source, joints,
    tau_M [N.m], F_v [N.m.s/rad]), the controller and the trajectory.

    A source that is a file is recorded as an absolute path with the SHA-256 of its bytes
    (``robot_sha256``), so a replay elsewhere finds that file, or knows it is not the same."""
    robot = controller.robot
    digest = file_sha256(robot.source) if robot.source else None
    return {
        "robot": robot.name,
        "robot_source": os.path.abspath(robot.source) if digest else robot.source,
        **({"robot_sha256": digest} if digest else {}),
        "joint_names": robot.joint_names,
        "joint_units": robot.position_units,  # "rad" or "m" per joint: the unit of q, e
        **({"locked_joints": dict(robot.locked_joints)} if robot.locked_joints else {}),
        "effort_limit": robot.effort_limit.tolist(),
        "friction": robot.friction.tolist(),
        "controller": controller.describe(),
        "trajectory": trajectory.describe(),
    }


#: The metadata keys the simulators write themselves: a user's ``metadata=`` may not replace
#: them (a run whose ``joint_names`` were not its robot's would be misread by every reader).
RESERVED_METADATA = frozenset({
    "robot", "robot_source", "robot_sha256", "joint_names", "joint_units", "locked_joints",
    "effort_limit", "friction", "plant_friction", "controller", "trajectory", "duration", "q0",
    "v0", "filter_init", "clip", "mode", "rate", "substeps", "integrator", "integrator_steps",
    "batch", "boundtrack_version",
})


def _plain(value: object) -> object:
    """numpy arrays and scalars in ``value`` as Python lists and numbers (JSON takes those)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def user_metadata(metadata: object) -> dict[str, object]:
    """A simulator's ``metadata=``, checked before the run: a mapping of text keys to what the
    run file keeps as JSON (numbers, text, lists and mappings; numpy arrays become lists), none
    of :data:`RESERVED_METADATA`. Refused naming the key and the fix, rather than failing when
    the run is saved."""
    if metadata is None:
        return {}
    if not isinstance(metadata, dict):
        raise InputError(f"metadata must be a dict of names to values, got a "
                         f"{type(metadata).__name__}")
    out: dict[str, object] = {}
    for key, value in metadata.items():
        if not isinstance(key, str):
            raise InputError(f"metadata key {key!r} is not text ({type(key).__name__}); keys "
                             "are text")
        if key in RESERVED_METADATA:
            raise InputError(f"metadata key {key!r} is one the run records itself; put yours "
                             f"under another name (the run's own: "
                             f"{', '.join(sorted(RESERVED_METADATA))})")
        plain = _plain(value)
        try:
            json.dumps(plain, allow_nan=True)
        except (TypeError, ValueError) as exc:
            raise InputError(f"metadata[{key!r}] cannot be kept with the run, which stores its "
                             f"metadata as JSON (numbers, text, lists, mappings): {exc}") from None
        out[key] = plain
    return out


def filter_init_metadata(filter_init: object) -> object:
    """r(0) as the run records it: the mode's name, or the vector [rad/s] as a list."""
    return filter_init if isinstance(filter_init, str) else np.asarray(filter_init).tolist()


#: Arrays without which a file is not a run (``v`` and ``qd_des`` are absent from older runs).
REQUIRED_ARRAYS = ("t", "q", "q_des", "e", "xi", "tau", "metadata")
#: Largest total size [bytes] of a run's arrays, as the archive's headers declare them, that
#: :func:`load_run` reads by default (an 8 MB archive can inflate to gigabytes).
MAX_RUN_BYTES = 2 << 30


def load_run(path: str | os.PathLike[str], *, max_bytes: int = MAX_RUN_BYTES) -> Run:
    """Load a run saved by :meth:`Run.save` (or ``boundtrack reproduce`` / ``track``).

    The file is not trusted. Before any array is read, the headers of the archive's members are
    checked: every required array present once; ``t`` float64 of shape (N,), N >= 1; ``q``,
    ``v``, ``q_des``, ``qd_des``, ``e``, ``xi``, ``tau`` float64 of shape (N, n) with the same N
    and n; ``metadata`` one string; no Python objects (nothing is unpickled); and the arrays
    declare at most ``max_bytes`` in all. Then ``t`` must be finite and strictly increasing [s],
    and the metadata a JSON mapping whose ``joint_names`` (n names), ``locked_joints``
    ({joint: finite value} [rad or m]), ``success`` and ``message`` have their types. Each
    refusal is an :class:`InputError` naming the file and what is wrong.
    """
    p = existing_file(path, InputError, missing="no such run file", kind="a run file",
                      give="give a run file (.npz) that boundtrack track or Run.save wrote")
    if p.suffix.lower() == ".toml":
        raise InputError(f"{p} is a TOML file, not a run: a run is the .npz that boundtrack "
                         f"track writes (boundtrack track {p} --out RUN.npz, then use RUN.npz)")
    try:
        with zipfile.ZipFile(p) as zf:
            members = _run_members(p, zf)
            headers = _checked_headers(p, zf, members, max_bytes)
            _check_layout(p, headers)
            arrays = {k: _read_member(zf, info) for k, info in members.items()}
    except InputError:
        raise  # already says what is wrong (InputError is a ValueError too)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, zlib.error,
            NotImplementedError) as exc:  # NotImplementedError: a compression zipfile lacks
        raise InputError(_unreadable(p, exc)) from exc
    _check_times(p, arrays["t"])
    meta = _run_metadata(p, arrays.pop("metadata"), arrays["q"].shape[1])
    n = arrays["q"].shape
    for k in RUN_ARRAYS:
        arrays.setdefault(k, np.full(n, np.nan))
    success = meta.pop("success", True)
    message = meta.pop("message", "")
    meta.pop("units", None)
    return Run(metadata=meta, success=success, message=message, **arrays)


#: What makes a run file, for messages about files that are not one.
WRITTEN_BY = ("runs are the .npz files that boundtrack track writes (--out RUN.npz), as do "
              "boundtrack reproduce (runs/<controller>.npz) and Run.save")


def _unreadable(p: Path, exc: BaseException) -> str:
    """What a file that cannot be read as a zip of arrays is, said from its first bytes: empty,
    truncated (a zip without its end), a single .npy array, something else, or damaged."""
    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(6)
            fh.seek(max(0, size - (1 << 16) - 22))  # the end record and its comment, at most
            ends = b"PK\x05\x06" in fh.read()
    except OSError as err:
        return f"{p}: cannot be read ({err.strerror or err})"
    if size == 0:
        return f"{p}: the file is empty (0 bytes), not a run saved by boundtrack; {WRITTEN_BY}"
    if head.startswith(b"PK\x03\x04") and not ends:
        return (f"{p}: not a readable .npz run file: it is truncated ({size} bytes, the end of "
                "the archive is missing: a copy, download or write cut short); copy it again "
                f"or write the run again: {WRITTEN_BY}")
    if head.startswith(b"PK\x03\x04"):
        return (f"{p}: not a readable .npz run file: the archive is damaged ({exc}); copy it "
                f"again or write the run again: {WRITTEN_BY}")
    if isinstance(exc, zipfile.BadZipFile) and head.startswith(b"\x93NUMPY"):
        return (f"{p}: one numpy array (.npy, as numpy.save writes), not a run saved by "
                f"boundtrack, which is an archive of several; {WRITTEN_BY}")
    if isinstance(exc, zipfile.BadZipFile):
        return (f"{p}: not a .npz archive, so not a run saved by boundtrack ({size} bytes that "
                f"are not a zip file); {WRITTEN_BY}")
    return (f"{p}: not a readable .npz run file: the archive is damaged ({exc}); copy it again "
            f"or write the run again: {WRITTEN_BY}")


def _run_members(p: Path, zf: zipfile.ZipFile) -> dict[str, zipfile.ZipInfo]:
    """The archive's members that a run reads, by array name (each present once)."""
    wanted = set(RUN_ARRAYS) | {"metadata"}
    members: dict[str, zipfile.ZipInfo] = {}
    for info in zf.infolist():
        name = info.filename.removesuffix(".npy")
        if name not in wanted or not info.filename.endswith(".npy"):
            continue  # not read: other members cannot change the run
        if name in members:
            raise InputError(
                f"{p}: the archive holds {info.filename} twice (a tampered or corrupt file: "
                "which one is the run's is undefined)"
            )
        members[name] = info
    missing = [k for k in REQUIRED_ARRAYS if k not in members]
    if len(missing) == len(REQUIRED_ARRAYS):
        held = [i.filename.removesuffix(".npy") for i in zf.infolist()]
        raise InputError(
            f"{p}: not a boundtrack run (missing arrays: {', '.join(missing)}): it holds "
            + (", ".join(held[:8]) + (f" and {len(held) - 8} more" if len(held) > 8 else "")
               if held else "nothing") + f"; {WRITTEN_BY}")
    if missing:
        named = ", ".join(k + (f" [{RUN_ARRAYS[k]}]" if k in RUN_ARRAYS else "")
                          for k in missing)
        raise InputError(
            f"{p}: not a boundtrack run (missing arrays: {named}): every run holds "
            f"{'it' if len(missing) == 1 else 'them'}, so the file was changed after boundtrack "
            f"wrote it, or written by something else; {WRITTEN_BY}")
    return members


def _checked_headers(
    p: Path, zf: zipfile.ZipFile, members: dict[str, zipfile.ZipInfo], max_bytes: int
) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Each member's (shape, dtype) from its .npy header, refusing objects and oversized runs."""
    headers: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    total = 0
    for name, info in members.items():
        with zf.open(info) as fh:
            version = npformat.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = npformat.read_array_header_1_0(fh)
            elif version == (2, 0):
                shape, _, dtype = npformat.read_array_header_2_0(fh)
            else:
                raise InputError(
                    f"{p}: array {name!r} is in .npy format {version[0]}.{version[1]}, not one a "
                    "run is saved in (1.0 or 2.0)"
                )
        if dtype.hasobject:
            raise InputError(
                f"{p}: array {name!r} holds Python objects (dtype {dtype}), which a run never "
                "does; they are not unpickled (a file from an untrusted source?)"
            )
        if any(d < 0 for d in shape):
            raise InputError(f"{p}: array {name!r} declares the impossible shape {shape}")
        size = math.prod(shape) * dtype.itemsize
        total += size
        if total > max_bytes:
            raise InputError(
                f"{p}: array {name!r} declares shape {shape} of {dtype} ({_bytes(size)}), which "
                f"brings the run to {_bytes(total)}, over the {_bytes(max_bytes)} load_run reads; "
                "not read (if the file is genuine, pass load_run(..., max_bytes=) a larger limit)"
            )
        headers[name] = (tuple(shape), dtype)
    return headers


def _check_layout(p: Path, headers: dict[str, tuple[tuple[int, ...], np.dtype]]) -> None:
    """Dtypes and shapes: t (N,), the others (N, n), float64; metadata one string."""
    problems = []
    meta_shape, meta_dtype = headers["metadata"]
    if meta_dtype.kind != "U" or meta_shape != ():
        problems.append(
            f"{p}: metadata must be one JSON string, got shape {meta_shape} of {meta_dtype}"
        )
    for name, (_, dtype) in headers.items():
        if name != "metadata" and (dtype.kind != "f" or dtype.itemsize != 8):
            problems.append(f"{p}: array {name!r} is {dtype}; a run's arrays are float64")
    problems += _shape_problems(p, {name: shape for name, (shape, _) in headers.items()
                                    if name != "metadata"})
    if problems:
        raise InputError("\n".join(problems))


def _shape_problems(p: Path, shapes: dict[str, tuple[int, ...]], empty: bool = False
                    ) -> list[str]:
    """What is wrong with a run's array shapes: t (N,), the others (N, n), N >= 1 (or 0 with
    ``empty``: a run stopped before its first sample), n >= 1."""
    problems = []
    t_shape = shapes["t"]
    if len(t_shape) != 1 or t_shape[0] < (0 if empty else 1):
        problems.append(f"{p}: t must be a 1-D array of N >= 1 times [s], got shape {t_shape}")
    n = shapes["q"][1:2]
    for name in RUN_ARRAYS:
        if name == "t" or name not in shapes:
            continue
        shape = shapes[name]
        if len(shape) != 2 or shape[1] < 1:
            problems.append(
                f"{p}: array {name!r} must be (samples, joints) = (N, n), got shape {shape}"
            )
        elif len(t_shape) == 1 and shape[0] != t_shape[0]:
            problems.append(f"{p}: array {name!r} has {shape[0]} samples, t has {t_shape[0]}")
        elif n and shape[1] != n[0]:
            problems.append(f"{p}: array {name!r} has {shape[1]} joints, q has {n[0]}")
    return problems


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    with zf.open(info) as fh:
        return npformat.read_array(fh, allow_pickle=False)


def _check_times(p: Path, t: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputError(f"{p}: t is not finite at sample {bad[0]} (t = {t[bad[0]]}) [s]")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise InputError(
            f"{p}: t does not increase at sample {k}: t = {t[k]:.9g} s after {t[k - 1]:.9g} s; "
            "the times of a run increase strictly"
        )


def _run_metadata(p: Path, raw: np.ndarray, n: int) -> dict[str, object]:
    """The metadata mapping, its known keys checked (``n``: the arrays' joint count)."""
    try:
        meta = json.loads(str(raw[()]))
    except RecursionError:
        raise InputError(f"{p}: the metadata is nested too deeply to be a run's") from None
    except ValueError as exc:
        raise InputError(f"{p}: the metadata is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise InputError(
            f"{p}: the metadata is a JSON {type(meta).__name__}, not a mapping {{key: value}}"
        )
    problems = []
    names = meta.get("joint_names")
    if names is not None and not (
        isinstance(names, list) and len(names) == n and all(isinstance(x, str) for x in names)
    ):
        problems.append(
            f"{p}: metadata joint_names must list the arrays' {n} joints, got {names!r}"
        )
    locked = meta.get("locked_joints")
    if locked is not None and not isinstance(locked, dict):
        problems.append(
            f"{p}: metadata locked_joints must be a mapping {{joint: value [rad or m]}}, got "
            f"{locked!r}"
        )
    for joint, value in locked.items() if isinstance(locked, dict) else ():
        if not _is_finite_number(value):
            problems.append(
                f"{p}: metadata locked_joints[{joint!r}] = {value!r} is not a finite number "
                "[rad or m]"
            )
    if not isinstance(meta.get("success", True), bool):
        problems.append(f"{p}: metadata success must be true or false, got {meta['success']!r}")
    if not isinstance(meta.get("message", ""), str):
        problems.append(f"{p}: metadata message must be a string, got {meta['message']!r}")
    if problems:
        raise InputError("\n".join(problems))
    return meta


def _is_finite_number(x: object) -> bool:
    """A JSON number that is finite (booleans are not numbers)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _bytes(n: int) -> str:
    """A size in bytes for messages: '8 GiB', '512 MiB', '3.1 kiB'."""
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("kiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} bytes"
