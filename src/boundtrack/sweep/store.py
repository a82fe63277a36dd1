"""The sweep's folder: results written batch by batch, atomically, so a sweep resumes.

Layout of ``DIR``:

- ``sweep.json``: the sweep's fingerprint (a hash of the file's content), name and size. A folder
  holding another sweep's results is refused rather than mixed.
- ``parts/part-<first>-<last>.parquet``: the rows of one finished batch, written to a temporary
  file and renamed (an interrupted write leaves no part). The members done are the union of the
  parts' ``member`` columns, so a resumed sweep computes exactly the members that are missing.
- ``results.parquet``: every part joined and sorted by member, written when all are done.
- ``.lock``: the process id of the sweep writing the folder; a lock whose process is gone (a
  sweep killed with SIGKILL) is taken over.
"""

from __future__ import annotations

import contextlib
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
        """Hold ``DIR/.lock`` while the sweep writes; refuse when a live process holds it."""
        self.out.mkdir(parents=True, exist_ok=True)
        lock = self.out / ".lock"
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = _read_pid(lock)
                if pid is not None and pid != os.getpid() and _alive(pid):
                    raise ConfigError(
                        f"{self.out}: another sweep (process {pid}) is writing this folder; wait "
                        "for it or choose another --out"
                    ) from None
                with contextlib.suppress(FileNotFoundError):
                    lock.unlink()  # a stale lock: its sweep was killed
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(str(os.getpid()))
            break
        else:  # pragma: no cover - another process raced us twice
            raise ConfigError(f"{self.out}: could not take the folder's lock {lock}")
        try:
            yield
        finally:
            with contextlib.suppress(FileNotFoundError):
                if _read_pid(lock) == os.getpid():
                    lock.unlink()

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


def _read_pid(path: Path) -> int | None:
    try:
        return int(path.read_text().strip() or "0") or None
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie (killed, not yet reaped by its parent) holds nothing
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True
