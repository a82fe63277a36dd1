"""Atomic file writes: a temporary file in the target's folder, then one rename.

Rules for the destination of every file boundtrack writes:

- it must be a regular file or not exist yet: a folder, a FIFO (named pipe), a character or block
  device or a socket is refused with an :class:`~boundtrack.errors.InputError` (a rename would
  replace the node itself by a plain file, ``/dev/null`` included);
- a symbolic link is written through: its target (every link followed) is replaced atomically and
  the link itself stays, as ``open(link, "w")`` would leave it; a dangling link creates its target
  when the target's folder exists; a link loop is refused;
- an existing file keeps its permission bits (a 0600 file stays 0600); a new file gets those of a
  plain ``open(path, "w")``: 0666 less the umask. Other hard links to an existing file keep its
  old contents, since the name is pointed at a new file.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import InputError

_NOT_REGULAR = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def resolve_destination(path: str | os.PathLike[str]) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or a symlink's final target.

    Raises :class:`InputError` naming ``path`` when the destination is not a regular file (or
    absent), is a symlink loop, or is a dangling link into a folder that does not exist.
    """
    given = Path(path)
    target = given
    if given.is_symlink():
        target = Path(os.path.realpath(given))
        if target.is_symlink():
            raise InputError(
                f"{given}: a symbolic link loop; point the link at a file or give another path"
            )
        if not target.parent.is_dir():
            raise InputError(
                f"{given}: a symbolic link to {target}, whose folder does not exist; fix the "
                "link or give another path"
            )
    try:
        st = target.stat()
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise InputError(f"{given}: cannot be written ({exc.strerror or exc})") from None
    for test, kind in _NOT_REGULAR:
        if test(st.st_mode):
            via = f" (the target of the link {given})" if target != given else ""
            raise InputError(
                f"{target}{via}: is {kind}, not a regular file; boundtrack writes regular files "
                "only: give the path of a file"
            )
    return target


def _mode_for(target: Path) -> int:
    """Permission bits for the new file: the existing file's, else 0666 less the umask."""
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        return 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``'s destination; on success rename it there.

    The destination follows the module's rules (checked before the caller writes and again just
    before the rename): regular files only, symbolic links written through to their target, an
    existing file's permission bits kept. On any exception the temporary file is removed, so an
    interrupted write never leaves a truncated file under the final name. ``suffix`` defaults to
    the target's own suffix (some writers, ``numpy.savez`` and matplotlib among them, pick the
    format from it).
    """
    target = resolve_destination(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.name}.",
        suffix=suffix if suffix is not None else target.suffix,
        dir=target.parent,
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        if resolve_destination(path) != target:  # pragma: no cover - the link changed meanwhile
            raise InputError(f"{path}: the destination changed while it was written; retry")
        os.chmod(tmp_path, _mode_for(target))
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`) and return ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)



def file_sha256(path: str | os.PathLike[str]) -> str | None:
    """The SHA-256 (hex) of a file's bytes, or None when it cannot be read."""
    try:
        with open(path, "rb") as fh:
            return hashlib.file_digest(fh, "sha256").hexdigest()
    except OSError:
        return None
