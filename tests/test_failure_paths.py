"""Failure paths a user or a script hits: special files, untrusted run files, a browser that
leaves early, a scheduler address that is not a scheduler, two sweeps on one folder."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from boundtrack._io import write_text_atomic
from boundtrack.control.trajectories import spline_from_csv
from boundtrack.errors import InputError

# ----------------------------------------------------------------------------------------------
# Atomic writes: where the destination is not a plain file


def test_atomic_write_destinations(tmp_path: Path) -> None:
    """FIFOs and folders are refused untouched; symlinks are written through; modes are kept."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match=r"pipe: is a FIFO \(named pipe\), not a regular file"):
        write_text_atomic(fifo, "x")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # still the FIFO, not a file put in its place
    link_to_fifo = tmp_path / "to_pipe"
    link_to_fifo.symlink_to(fifo)
    with pytest.raises(InputError, match=r"pipe \(the target of the link .*to_pipe\): is a FIFO"):
        write_text_atomic(link_to_fifo, "x")
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(InputError, match="folder: is a folder, not a regular file"):
        write_text_atomic(folder, "x")
    assert folder.is_dir() and list(folder.iterdir()) == []

    # a symlink: its target is replaced (keeping the target's mode), the link itself stays
    real = tmp_path / "data" / "real.toml"
    real.parent.mkdir()
    real.write_text("old")
    os.chmod(real, 0o640)
    link = tmp_path / "link.toml"
    link.symlink_to(Path("data") / "real.toml")  # relative, as `ln -s` makes them
    chain = tmp_path / "chain.toml"
    chain.symlink_to(link)
    old_umask = os.umask(0o022)
    try:
        write_text_atomic(chain, "through two links")
        secret = tmp_path / "secret.toml"
        secret.write_text("a")
        os.chmod(secret, 0o600)
        write_text_atomic(secret, "b")
        os.umask(0o027)
        fresh = write_text_atomic(tmp_path / "fresh.toml", "c")
        dangling = tmp_path / "dangling.toml"
        dangling.symlink_to(tmp_path / "data" / "made.toml")
        write_text_atomic(dangling, "d")
    finally:
        os.umask(old_umask)
    assert os.readlink(link) == str(Path("data") / "real.toml") and os.readlink(chain) == str(link)
    assert real.read_text() == "through two links"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640
    assert secret.read_text() == "b" and stat.S_IMODE(secret.stat().st_mode) == 0o600
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o640  # 0666 & ~0027
    assert dangling.is_symlink() and (tmp_path / "data" / "made.toml").read_text() == "d"
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    with pytest.raises(InputError, match="loop: a symbolic link loop"):
        write_text_atomic(loop, "x")
    names = [p.name for p in tmp_path.iterdir()] + [p.name for p in real.parent.iterdir()]
    assert not [n for n in names if n.startswith(".")]  # no temporary file left anywhere


# ----------------------------------------------------------------------------------------------
# CSV trajectories saved by spreadsheets


def test_csv_with_utf8_bom(tmp_path: Path) -> None:
    """A byte-order mark before the header (Excel's "CSV UTF-8") is not part of the 't' column."""
    body = "t,joint1,joint2 [deg]\n0,0,0\n1,0.5,90\n2,0,0\n"
    plain, marked = tmp_path / "plain.csv", tmp_path / "marked.csv"
    plain.write_text(body, encoding="utf-8")
    marked.write_bytes(b"\xef\xbb\xbf" + body.encode())
    commented = tmp_path / "commented.csv"
    commented.write_text("# waypoints\n" + body, encoding="utf-8-sig")  # BOM before a comment
    for path in (marked, commented):
        traj = spline_from_csv(path, ["joint1", "joint2"])
        for t, q in ((0.0, [0.0, 0.0]), (1.0, [0.5, np.pi / 2]), (2.0, [0.0, 0.0])):
            np.testing.assert_allclose(traj.evaluate(t)[0], q, atol=1e-12)  # the waypoints
        np.testing.assert_array_equal(
            traj.evaluate(0.37)[0], spline_from_csv(plain, ["joint1", "joint2"]).evaluate(0.37)[0]
        )
