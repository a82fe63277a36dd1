"""What a sweep's results depend on, by content, and the sweep's fingerprint computed from it.

A member's row is a deterministic function of:

- the sweep file: its parsed tables (comments and layout do not count);
- the robot's URDF, by the SHA-256 of its bytes (for a catalog name, the file the name loads).
  Meshes are not read: the inertial data is in the URDF itself, meshes only shape the viewer's
  picture;
- a CSV trajectory (``[setup] trajectory.csv``), by the SHA-256 of its bytes;
- the versions of the packages that compute the numbers: boundtrack, Pinocchio, NumPy, SciPy,
  and numba when the compiled kernels are on (``BOUNDTRACK_NUMBA=0`` turns them off).

:func:`sweep_inputs` lists them as ``{input: {"sha256" or "version": ..., "path": ...}}``;
:func:`fingerprint_of` hashes that list without the paths, so a sweep moved to another folder
with its files still resumes, and an edited file never does. The sweep's folder records both
(``sweep.json`` and every part), and :func:`changes` names the inputs that differ.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import json
import os
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pinocchio as pin
import scipy

from .._io import file_sha256
from .._version import __version__
from ..model.catalog import urdf_file


class SweptSetting(Protocol):
    """What :func:`sweep_inputs` reads of a sweep (a :class:`~boundtrack.sweep.spec.SweepSpec`):
    its parsed tables, its file's path and its setup (robot, trajectory)."""

    raw: dict[str, Any]
    path: str
    setup: Any

#: Inputs: {name: {"sha256": hex digest, or "version": text, "path": where it was read}}.
Inputs = dict[str, dict[str, str]]

#: How an input is named in messages, by key of :func:`sweep_inputs` (packages: their name).
_SUBJECTS = {"urdf": "the URDF", "csv": "the trajectory CSV", "sweep file": "the sweep file"}


def file_digest(path: str | os.PathLike[str]) -> dict[str, str]:
    """``{"path", "sha256"}`` of a file's bytes; ``"sha256"`` is ``"missing"`` when it cannot
    be read (loading it then says why)."""
    return {"path": str(path), "sha256": file_sha256(path) or "missing"}


@functools.lru_cache(maxsize=1)
def _installed(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def package_versions() -> dict[str, str]:
    """Versions of the packages a member's numbers come from (numba: "off" when unused)."""
    off = os.environ.get("BOUNDTRACK_NUMBA", "1").strip().lower() in ("0", "false", "no", "off")
    numba = None if off else _installed("numba")
    return {
        "boundtrack": __version__,
        "pinocchio": str(pin.__version__),
        "numpy": str(np.__version__),
        "scipy": str(scipy.__version__),
        "numba": numba or "off",
    }


def sweep_inputs(spec: SweptSetting) -> Inputs:
    """Everything the results of ``spec``'s members depend on (see the module docstring)."""
    text = json.dumps(spec.raw, sort_keys=True, default=str)
    inputs: Inputs = {
        "sweep file": {"path": spec.path, "sha256": hashlib.sha256(text.encode()).hexdigest()},
        "urdf": file_digest(urdf_file(spec.setup.robot)),
    }
    csv = spec.setup.trajectory.get("csv")
    if isinstance(csv, str):
        inputs["csv"] = file_digest(csv)
    for package, version in package_versions().items():
        inputs[package] = {"version": version}
    return inputs


def fingerprint_of(inputs: Inputs) -> str:
    """16 hex digits of the SHA-256 of ``inputs`` without their paths."""
    bare = {k: _bare(d) for k, d in inputs.items()}
    return hashlib.sha256(json.dumps(bare, sort_keys=True).encode()).hexdigest()[:16]


def _bare(entry: dict[str, str] | None) -> dict[str, str] | None:
    return None if entry is None else {f: v for f, v in entry.items() if f != "path"}


def _subject(key: str, entry: dict[str, str] | None) -> str:
    if key in _SUBJECTS:
        path = (entry or {}).get("path")
        return f"{_SUBJECTS[key]} {Path(path).name}" if path else _SUBJECTS[key]
    return f"the {key} version"


def _value(entry: dict[str, str] | None) -> str:
    if entry is None:
        return "none"
    if "sha256" in entry:
        digest = entry["sha256"]
        return digest if digest == "missing" else f"{digest[:8]}.."
    return entry.get("version", "?")


def changes(old: Inputs, new: Inputs) -> list[tuple[str, str]]:
    """(subject, "sha256 ab12cd34.. -> 9f00e1aa..") for each input that differs, in a stable
    order: the URDF, the CSV, the sweep file, then the package versions."""
    out = []
    rank = {k: i for i, k in enumerate(_SUBJECTS)}
    for key in sorted(set(old) | set(new), key=lambda k: (rank.get(k, len(rank)), k)):
        a, b = old.get(key), new.get(key)
        if _bare(a) == _bare(b):
            continue
        kind = "sha256" if "sha256" in (b or a or {}) else "version"
        out.append((_subject(key, b or a), f"{kind} {_value(a)} -> {_value(b)}"))
    return out
