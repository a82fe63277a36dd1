"""The sweep's folder: results written batch by batch, atomically, so a sweep resumes.

Layout of ``DIR``:

- ``sweep.json``: the sweep's fingerprint (a hash of the file's content), name and size. A folder
  holding another sweep's results is refused rather than mixed.
- ``parts/part-<first>-<last>.parquet``: the rows of one finished batch, written to a temporary
  file and renamed (an interrupted write leaves no part). The members done are the union of the
  parts' ``member`` columns, so a resumed sweep computes exactly the members that are missing.
- ``results.parquet``: every part joined and sorted by member, written when all are done.
- ``.lock``: locked with ``flock`` by the sweep writing the folder, for the sweep's whole life;
  the kernel releases it when that process ends, however it ends (SIGKILL included), so there is
  no stale lock to judge. While held it holds the holder's process id, for messages only; it is
  left in place, empty, when the sweep is done (removing it would let two sweeps lock two files).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

from .._io import atomic_path, write_text_atomic
from ..errors import BoundtrackError, ConfigError, MissingDependencyError


def _pandas():  # type: ignore[no-untyped-def]
    try:
        import pandas as pd
        import pyarrow  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(exc.name or "pandas", "sweep") from None
    return pd


class SweepStore:
    """Reads and writes one sweep's folder (see the module docstring)."""

    def __init__(self, out: str | os.PathLike[str], fingerprint: str, name: str, size: int) -> None:
        self.out = Path(out)
        self.parts = self.out / "parts"
        self.fingerprint = fingerprint
        self.name = name
        self.size = size

    # -- lock -----------------------------------------------------------------------------------
    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold an exclusive OS lock on ``DIR/.lock`` while the sweep writes; refuse the folder
        when another process holds it (the kernel drops a lock when its holder dies)."""
        self.out.mkdir(parents=True, exist_ok=True)
        lock = self.out / ".lock"
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = _holder_pid(fd)
                who = f"process {pid} holds" if pid is not None else "a process holds"
                raise ConfigError(
                    f"{self.out}: another sweep is writing this folder ({who} its lock {lock}); "
                    "wait for it to finish or choose another --out"
                ) from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            try:
                yield
            finally:
                with contextlib.suppress(OSError):
                    os.ftruncate(fd, 0)  # still locked: nobody reads a PID that has gone
        finally:
            os.close(fd)  # releases the lock

    # -- state ----------------------------------------------------------------------------------
    def open(self) -> None:
        """Check (or write) ``sweep.json`` and remove temporary files an interrupted write left."""
        meta_path = self.out / "sweep.json"
        meta = {"fingerprint": self.fingerprint, "name": self.name, "members": self.size}
        if meta_path.is_file():
            try:
                old = json.loads(meta_path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = {}
            if old.get("fingerprint") != self.fingerprint:
                raise ConfigError(
                    f"{self.out} holds the results of another sweep ({old.get('name', '?')!r}, "
                    f"{old.get('members', '?')} members) or of an earlier version of this file; "
                    "choose another --out or delete the folder"
                )
        else:
            write_text_atomic(meta_path, json.dumps(meta, indent=2) + "\n")
        self.parts.mkdir(parents=True, exist_ok=True)
        for tmp in self.parts.glob(".part-*"):
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()

    def part_files(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet"))

    def done(self) -> set[int]:
        """Members whose rows are on disk."""
        pd = _pandas()
        done: set[int] = set()
        for f in self.part_files():
            ids = pd.read_parquet(f, columns=["member"])["member"].tolist()
            dup = done.intersection(ids)
            if dup:
                raise BoundtrackError(
                    f"{f}: members {sorted(dup)[:5]} are in two parts; delete {self.out} and rerun"
                )
            done.update(int(i) for i in ids)
        return done

    def write_part(self, rows: Sequence[dict[str, object]]) -> Path:
        """Write one finished batch's rows atomically; return the part's path."""
        pd = _pandas()
        ids = [int(r["member"]) for r in rows]  # type: ignore[call-overload]
        path = self.parts / f"part-{min(ids):07d}-{max(ids):07d}.parquet"
        frame = pd.DataFrame(list(rows))
        with atomic_path(path) as tmp:
            frame.to_parquet(tmp, index=False)
        return path

    def table(self):  # type: ignore[no-untyped-def]
        """Every row on disk as one DataFrame sorted by member (checked: none twice)."""
        pd = _pandas()
        files = self.part_files()
        if not files:
            return pd.DataFrame()
        frame = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
        frame = frame.sort_values("member", kind="stable").reset_index(drop=True)
        if frame["member"].duplicated().any():
            raise BoundtrackError(
                f"{self.out}: a member appears twice; delete the folder and rerun"
            )
        return frame

    def write_results(self, frame) -> Path:  # type: ignore[no-untyped-def]
        path = self.out / "results.parquet"
        with atomic_path(path) as tmp:
            frame.to_parquet(tmp, index=False)
        return path


def _holder_pid(fd: int) -> int | None:
    """The process id the lock's holder wrote in the file (for the message), if any."""
    try:
        text = os.pread(fd, 32, 0).decode("ascii").strip()
        return int(text) if text.isdigit() else None
    except (OSError, UnicodeDecodeError):
        return None
