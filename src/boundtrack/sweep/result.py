"""What a finished sweep hands back: :class:`SweepResult` (written by the runner, read by the
report)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .spec import SweepSpec


@dataclass
class SweepResult:
    """What a finished sweep wrote: the table, the files, and how much was computed now."""

    spec: SweepSpec
    out: Path
    table: object  # pandas.DataFrame, one row per member
    effort_limit: object = None  # tau_M per joint [N.m]
    files: list[Path] = field(default_factory=list)
    computed: int = 0
    reused: int = 0
    wall_time: float = 0.0  # [s]

    def __repr__(self) -> str:
        """One line: the sweep, its members, how many were computed now or reused, the wall
        time and the folder (not the spec, the table and every file)."""
        rows = getattr(self.table, "shape", (0,))[0]
        return (f"SweepResult({self.spec.name!r}: {rows} members, {self.computed} computed, "
                f"{self.reused} reused, {self.wall_time:.1f} s; {len(self.files)} files in "
                f"{self.out})")
