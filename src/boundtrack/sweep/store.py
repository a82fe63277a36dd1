"""The sweep's folder: results written batch by batch, atomically, so a sweep resumes.

Layout of ``DIR``:

- ``sweep.json``: the sweep's fingerprint, name and size, and the inputs the fingerprint is
  computed from (:mod:`boundtrack.sweep.inputs`: the sweep's tables, the SHA-256 of its URDF and
  CSV files, package versions).
- ``parts/part-<first>-<last>.parquet``: the rows of one finished batch, written to a temporary
  file and renamed (an interrupted write leaves no part), with the fingerprint and inputs in the
  file's own metadata (key ``boundtrack.sweep``). The members done are the union of the parts'
  ``member`` columns, so a resumed sweep computes exactly the members that are missing.
- ``results.parquet``: every part joined and sorted by member, written when all are done (with
  the same metadata).

A folder whose ``sweep.json`` or any part records another fingerprint is refused, naming the
input that changed ("the URDF arm.urdf changed since the parts in DIR were computed (sha256
ab12.. -> cd34..)"), so results of two models are never mixed; a part recording none (not
written by a sweep of this version) is refused too, ``sweep.json`` deleted or not. A part that
cannot be read (cut short or damaged outside boundtrack) is moved aside as
``parts/corrupt-*.parquet``, said so, and its members are computed again.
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
from .inputs import Inputs, changes

#: Key of the fingerprint and inputs in the metadata of every parquet file a sweep writes.
META_KEY = b"boundtrack.sweep"


def _pandas():  # type: ignore[no-untyped-def]
    try:
        import pandas as pd
        import pyarrow  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(exc.name or "pandas", "sweep") from None
    return pd


def _arrow():  # type: ignore[no-untyped-def]
    """(pyarrow, pyarrow.parquet), or the sweep extra named."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise MissingDependencyError(exc.name or "pyarrow", "sweep") from None
    return pa, pq


class SweepStore:
    """Reads and writes one sweep's folder (see the module docstring)."""

    def __init__(
        self,
        out: str | os.PathLike[str],
        fingerprint: str,
        name: str,
        size: int,
        inputs: Inputs | None = None,
    ) -> None:
        self.out = Path(out)
        self.parts = self.out / "parts"
        self.fingerprint = fingerprint
        self.name = name
        self.size = size
        self.inputs: Inputs = dict(inputs or {})
        #: What the store did that the user should hear of (a corrupt part moved aside).
        self.notes: list[str] = []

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
    def check(self) -> None:
        """Refuse a folder holding results of other inputs, touching nothing (not even the
        lock): ``sweep.json`` and every readable part must record this sweep's fingerprint."""
        _pandas()  # the sweep extra, checked (and imported) before any member is computed
        meta_path = self.out / "sweep.json"
        if meta_path.is_file():
            try:
                old = json.loads(meta_path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = {}
            old = old if isinstance(old, dict) else {}
            if old.get("fingerprint") != self.fingerprint:
                raise ConfigError(self._refusal(old, f"{meta_path}"))
        for f in self.part_files():
            self._read_members(f, set_aside=False)

    def open(self) -> None:
        """Check (or write) ``sweep.json``, remove temporary files an interrupted write left, and
        check every part's fingerprint (:meth:`done`) before ``sweep.json`` is written."""
        self.check()
        meta_path = self.out / "sweep.json"
        self.parts.mkdir(parents=True, exist_ok=True)
        for tmp in self.parts.glob(".part-*"):
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        self.done()
        if not meta_path.is_file():
            meta = {"fingerprint": self.fingerprint, "name": self.name, "members": self.size,
                    "inputs": self.inputs}
            write_text_atomic(meta_path, json.dumps(meta, indent=2) + "\n")

    def _refusal(self, recorded: dict[str, object], where: str) -> str:
        """Why the results recorded in ``where`` (with their fingerprint and inputs) are not this
        sweep's, naming each input that changed, and the fix."""
        fix = f"delete {self.out} or use another --out"
        old_inputs = recorded.get("inputs")
        if isinstance(old_inputs, dict):  # read from a file: keep only entries of the right shape
            old_inputs = {str(k): {str(f): str(x) for f, x in v.items()}
                          for k, v in old_inputs.items() if isinstance(v, dict)}
        diff = changes(old_inputs, self.inputs) if isinstance(old_inputs, dict) else []
        if recorded.get("name", self.name) != self.name:
            return (f"{self.out} holds the results of another sweep ({recorded.get('name')!r}, "
                    f"{recorded.get('members', '?')} members; this one is {self.name!r}): {fix}")
        if diff:
            (subject, detail), *more = diff
            also = "".join(f"; {s} changed too ({d})" for s, d in more)
            return (f"{subject} changed since the parts in {self.out} were computed ({detail})"
                    f"{also}: {fix}")
        if recorded.get("fingerprint") is None:
            return (f"{where} records no sweep fingerprint (written by an earlier version of "
                    f"boundtrack, or not by a sweep), so its results cannot be trusted to be "
                    f"this sweep's: {fix}")
        return (f"{self.out} holds the results of another sweep "
                f"({recorded.get('name', '?')!r}, {recorded.get('members', '?')} members) or of "
                f"an earlier version of boundtrack: {fix}")

    def part_files(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet"))

    def _read_members(self, f: Path, set_aside: bool = True) -> list[int] | None:
        """The members of part ``f``, after checking the fingerprint it records; None when the
        part cannot be read (then, with ``set_aside``, it is moved aside and said so)."""
        _, pq = _arrow()
        try:
            part = pq.ParquetFile(f)
            recorded = json.loads((part.schema_arrow.metadata or {}).get(META_KEY, b"{}"))
            ids = part.read(columns=["member"]).column("member").to_pylist()
        except (OSError, ValueError, KeyError) as exc:  # pyarrow's errors derive from these
            if not set_aside:
                return None
            aside = f.with_name(f"corrupt-{f.name}")
            os.replace(f, aside)
            self.notes.append(
                f"{f}: not a readable part ({str(exc).splitlines()[0] if str(exc) else exc!r}); "
                f"moved to {aside.name}, its members are computed again"
            )
            return None
        if not isinstance(recorded, dict) or recorded.get("fingerprint") != self.fingerprint:
            raise ConfigError(self._refusal(recorded if isinstance(recorded, dict) else {},
                                            str(f)))
        return [int(i) for i in ids]

    def done(self) -> set[int]:
        """Members whose rows are on disk, in parts of this sweep (checked: each part records
        this sweep's fingerprint; no member is in two parts)."""
        done: set[int] = set()
        for f in self.part_files():
            ids = self._read_members(f)
            if ids is None:
                continue
            dup = done.intersection(ids)
            if dup:
                raise BoundtrackError(
                    f"{f}: members {sorted(dup)[:5]} are in two parts; delete {self.out} and rerun"
                )
            done.update(ids)
        return done

    def write_part(self, rows: Sequence[dict[str, object]]) -> Path:
        """Write one finished batch's rows atomically; return the part's path."""
        pd = _pandas()
        ids = [int(r["member"]) for r in rows]  # type: ignore[call-overload]
        path = self.parts / f"part-{min(ids):07d}-{max(ids):07d}.parquet"
        self._write(pd.DataFrame(list(rows)), path)
        return path

    def _write(self, frame, path: Path) -> None:  # type: ignore[no-untyped-def]
        """``frame`` to parquet file ``path`` atomically, with this sweep's fingerprint and inputs
        in the file's metadata."""
        pa, pq = _arrow()
        table = pa.Table.from_pandas(frame, preserve_index=False)
        stamp = json.dumps({"fingerprint": self.fingerprint, "name": self.name,
                            "inputs": self.inputs}, sort_keys=True)
        table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                               META_KEY: stamp.encode()})
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)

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
        self._write(frame, path)
        return path


def _holder_pid(fd: int) -> int | None:
    """The process id the lock's holder wrote in the file (for the message), if any."""
    try:
        text = os.pread(fd, 32, 0).decode("ascii").strip()
        return int(text) if text.isdigit() else None
    except (OSError, UnicodeDecodeError):
        return None
