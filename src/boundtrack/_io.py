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

Commands check every path they will write with :func:`check_output` before the work (a
simulation, a sweep, a scene), so a bad ``--out`` costs nothing; a write that still fails after
the work (a full disk) goes through :func:`write_or_keep`, which keeps the result in the
system's temporary folder and says where.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from .errors import BoundtrackError, InputError

_NOT_REGULAR = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def user_path(path: str | os.PathLike[str], base: str | os.PathLike[str] | None = None) -> Path:
    """``path`` as a shell reads it: a leading ``~`` (or ``~user``) is that home folder; a path
    still relative is then taken from ``base`` when given (an experiment file's folder). A ``~``
    elsewhere, or of a user this machine does not know, is kept as written."""
    p = Path(path)
    if str(p).startswith("~"):
        try:
            p = p.expanduser()
        except RuntimeError:  # no such user, or no home folder known
            pass
    return p if base is None or p.is_absolute() else Path(base) / p


def existing_file(path: str | os.PathLike[str], error: Callable[[str], Exception], *,
                  missing: str, kind: str, give: str) -> Path:
    """``path`` as a Path when it names a regular file to read; else ``error`` naming it:
    ``missing`` when nothing is there ("no such run file"), a folder as not ``kind`` ("a run
    file"), a device, FIFO or socket as not a regular file, each followed by ``give``, what to
    give instead."""
    p = Path(path)
    if not p.exists():
        link = _link_problem(p)
        raise error(f"{p}: {link}; {give}" if link else f"{p}: {missing}")
    if p.is_dir():
        raise error(f"{p}: is a folder, not {kind}; {give}")
    if not p.is_file():
        raise error(f"{p}: is not a regular file (a device, a FIFO or a socket); {give}")
    return p


def _link_problem(p: Path) -> str | None:
    """What is wrong with ``p`` when it is a symbolic link that leads nowhere: a link loop, or
    a link to a path that does not exist; None otherwise."""
    if not p.is_symlink() or p.exists():
        return None
    target = Path(os.path.realpath(p))
    return ("is a symbolic link loop" if target.is_symlink()
            else f"is a symbolic link to {target}, which does not exist")


def folder_problem(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` is not a folder to read from ("no such folder", "is a file, not a folder",
    a broken link or a link loop), or None when it is one."""
    p = Path(path)
    if p.is_dir():
        return None
    link = _link_problem(p)
    if link is not None:
        return link
    if p.exists():
        return "is a file, not a folder" if p.is_file() else "is not a folder (a device, a FIFO " \
            "or a socket)"
    return "no such folder"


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


def check_output(
    path: str | os.PathLike[str],
    what: str = "output",
    *,
    suffix: str | tuple[str, ...] | None = None,
    kind: str = "file",
) -> Path:
    """Check, before any work, that ``path`` can be written; return it.

    ``kind="file"``: a destination :func:`resolve_destination` accepts, ending in ``suffix``
    (one or several, case-insensitive) when given. ``kind="folder"``: a folder or nothing yet.
    Either way, the nearest existing folder on the way must be a folder (not a file) that this
    process can create files in (checked by creating and removing a hidden file, which also
    catches read-only file systems and ``/proc``). Nothing is left behind. Problems raise an
    :class:`InputError` starting with ``what`` (the option: ``"--out run.txt"``) and saying how
    to fix it.
    """
    given = Path(path)
    where = f"{what} {given}"
    if kind == "folder":
        if given.exists() and not given.is_dir():
            raise InputError(f"{where}: is a file, not a folder; give a folder (it is created "
                             "if missing)")
        _check_writable_folder(given, where)
        return given
    if suffix is not None:
        wanted = (suffix,) if isinstance(suffix, str) else tuple(suffix)
        if given.suffix.lower() not in wanted:
            raise InputError(f"{where}: give a name ending in {' or '.join(wanted)}, like "
                             f"{given.stem or 'out'}{wanted[0]}")
    _nearest_folder(given.parent, where)  # "under a file" said as such
    try:
        folder = resolve_destination(given).parent
    except InputError as exc:
        raise InputError(f"{what} {exc}") from None
    _check_writable_folder(folder, where)
    return given


def _nearest_folder(folder: Path, where: str) -> Path:
    """The nearest existing folder at or above ``folder``; a file on the way is refused."""
    existing = folder
    while not (existing.exists() or existing.is_symlink()):
        existing = existing.parent
    if existing.is_symlink() and not existing.exists():
        raise InputError(f"{where}: {existing} is a broken symbolic link; fix it or give "
                         "another path")
    if not existing.is_dir():
        raise InputError(f"{where}: {existing} is a file, not a folder, so nothing can be "
                         "written under it; give another path")
    return existing


def _check_writable_folder(folder: Path, where: str) -> None:
    """The nearest existing folder at or above ``folder`` accepts new files."""
    existing = _nearest_folder(folder, where)
    problem = None
    if not os.access(existing, os.W_OK | os.X_OK):
        problem = "permission denied"
    else:
        st = existing.stat()
        try:
            fd, probe = tempfile.mkstemp(prefix=".boundtrack-check-", dir=existing)
        except OSError as exc:
            problem = exc.strerror or str(exc)
        else:
            os.close(fd)
            os.unlink(probe)
            with contextlib.suppress(OSError):  # the folder's dates as they were
                os.utime(existing, ns=(st.st_atime_ns, st.st_mtime_ns))
    if problem is not None:
        below = "" if existing == folder else f" (where {folder} would be created)"
        raise InputError(f"{where}: cannot write in the folder {existing}{below}: {problem}; "
                         "give a path in a folder you can write")


def write_or_keep(
    path: str | os.PathLike[str], write: Callable[[Path], object], what: str,
    kind: str = "file",
) -> Path:
    """``write(path)``, after the work; when the disk refuses (full, permissions changed
    meanwhile: an ``OSError``), ``write`` a new file (or folder, ``kind="folder"``) in the
    system's temporary folder instead and raise a :class:`BoundtrackError` (exit 3) naming both,
    so the result of the work is not lost."""
    target = Path(path)
    try:
        write(target)
        return target
    except OSError as exc:
        reason = exc.strerror or str(exc)
    stem = f"boundtrack-{target.stem or 'out'}-"
    if kind == "folder":
        kept = Path(tempfile.mkdtemp(prefix=stem))
    else:
        fd, name = tempfile.mkstemp(prefix=stem, suffix=target.suffix)
        os.close(fd)
        kept = Path(name)
    try:
        write(kept)
    except OSError as exc:
        if kind == "folder":
            shutil.rmtree(kept, ignore_errors=True)
        else:
            kept.unlink(missing_ok=True)
        raise BoundtrackError(
            f"{target}: could not be written ({reason}), nor kept in {kept.parent} "
            f"({exc.strerror or exc}): the {what} is lost; free some space or give another path"
        ) from None
    raise BoundtrackError(
        f"{target}: could not be written ({reason}), so the {what} went to {kept} instead: "
        "move it where you want it"
    )
