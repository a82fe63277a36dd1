"""A simulated run: time series and metadata, saved to and loaded from ``.npz``."""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._io import atomic_path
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


@dataclass
class Run:
    """Samples of one closed-loop run on a uniform time grid.

    Shapes: ``t`` (N,), every other array (N, n) for n joints. Angles in joint coordinates [rad].
    ``success`` is False when the run stopped early; ``message`` says why.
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

    @property
    def joint_names(self) -> list[str]:
        return list(self.metadata.get("joint_names", [f"joint{i + 1}" for i in range(self.dof)]))  # type: ignore[arg-type]

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the run to ``path`` (.npz) atomically; return the path."""
        target = Path(path)
        if target.suffix != ".npz":
            raise InputError(f"{target}: a run is saved as .npz; use a name ending in .npz")
        meta = dict(self.metadata, success=self.success, message=self.message, units=RUN_ARRAYS)
        arrays = {k: getattr(self, k) for k in RUN_ARRAYS}
        with atomic_path(target) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, metadata=np.array(json.dumps(meta)), **arrays)
        return target


def setting_metadata(controller: TrackingController, trajectory: Trajectory) -> dict[str, object]:
    """The metadata a simulated run starts with: the controller's robot (name, source, joints,
    tau_M [N.m], F_v [N.m.s/rad]), the controller and the trajectory."""
    robot = controller.robot
    return {
        "robot": robot.name,
        "robot_source": robot.source,
        "joint_names": robot.joint_names,
        "effort_limit": robot.effort_limit.tolist(),
        "friction": robot.friction.tolist(),
        "controller": controller.describe(),
        "trajectory": trajectory.describe(),
    }


def filter_init_metadata(filter_init: object) -> object:
    """r(0) as the run records it: the mode's name, or the vector [rad/s] as a list."""
    return filter_init if isinstance(filter_init, str) else np.asarray(filter_init).tolist()


def load_run(path: str | os.PathLike[str]) -> Run:
    """Load a run saved by :meth:`Run.save` (or ``boundtrack reproduce`` / ``track``)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such run file")
    try:
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in ("t", "q", "q_des", "e", "xi", "tau", "metadata") if k not in z]
            if missing:
                raise InputError(
                    f"{p}: not a boundtrack run (missing arrays: {', '.join(missing)})"
                )
            arrays = {k: np.array(z[k]) for k in RUN_ARRAYS if k in z}
            meta = json.loads(str(z["metadata"]))
    except InputError:
        raise  # already says what is wrong (InputError is a ValueError too)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise InputError(f"{p}: not a readable .npz run file ({exc})") from exc
    n = arrays["q"].shape
    for k in RUN_ARRAYS:
        arrays.setdefault(k, np.full(n, np.nan))
    success = bool(meta.pop("success", True))
    message = str(meta.pop("message", ""))
    meta.pop("units", None)
    return Run(metadata=meta, success=success, message=message, **arrays)
