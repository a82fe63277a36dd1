"""Atomic writes give ordinary file permissions."""

from __future__ import annotations

import os
import stat

from boundtrack._io import atomic_path, write_text_atomic


def test_atomic_files_get_the_umask_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        p = write_text_atomic(tmp_path / "a.txt", "x")
        with atomic_path(tmp_path / "b.bin") as tmp:
            tmp.write_bytes(b"y")
    finally:
        os.umask(old)
    for name in ("a.txt", "b.bin"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644
    assert p.read_text() == "x"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["a.txt", "b.bin"]
