"""Failure paths a user or a script hits: special files, untrusted run files, a browser that
leaves early, a scheduler address that is not a scheduler, two sweeps on one folder."""

from __future__ import annotations

import asyncio
import base64
import gc
import http.server
import io
import json
import logging
import os
import re
import socket
import stat
import struct
import subprocess
import sys
import threading
import time
import tracemalloc
import zipfile
import zlib
from pathlib import Path

import numpy as np
import numpy.lib.format as npformat
import pytest

import boundtrack as bt
from boundtrack._io import write_text_atomic
from boundtrack.control.trajectories import spline_from_csv
from boundtrack.errors import InputError
from boundtrack.sim.run import RUN_ARRAYS, load_run
from boundtrack.sweep import load_sweep

ROOT = Path(__file__).resolve().parent.parent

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



def test_toml_with_utf8_bom(tmp_path: Path) -> None:
    """A byte-order mark before an experiment or sweep file (Windows editors write one) is not
    read as a TOML statement: the file loads as it does without the mark."""
    body = (ROOT / "examples" / "paper_2dof.toml").read_text(encoding="utf-8")
    marked = tmp_path / "paper_2dof.toml"
    marked.write_bytes(b"\xef\xbb\xbf" + body.encode())
    loaded = bt.load_experiment(marked)
    plain = bt.load_experiment(ROOT / "examples" / "paper_2dof.toml")
    np.testing.assert_array_equal(loaded.gains.kp, plain.gains.kp)
    assert loaded.duration == plain.duration == 10.0
    sweep = tmp_path / "sweep.toml"
    sweep.write_text((ROOT / "examples" / "sweep_error_gains.toml").read_text(),
                     encoding="utf-8-sig")
    assert load_sweep(sweep).name == "error_gains_2dof"

# ----------------------------------------------------------------------------------------------
# Run files from elsewhere: checked from the archive's headers before any array is read

_N = 11  # samples of the small run below


def _run_arrays() -> dict[str, np.ndarray]:
    """The members of a small, valid run file of a 2-joint arm: t = 0, 0.1, ..., 1 s."""
    t = np.linspace(0.0, 1.0, _N)
    arrays = {k: np.outer(t, [1.0, -2.0]) for k in RUN_ARRAYS if k != "t"}
    meta = {"joint_names": ["joint1", "joint2"], "locked_joints": {"joint3": 0.5}}
    return dict(arrays, t=t, metadata=np.array(json.dumps(meta)))


def _with(**changes: object) -> dict[str, np.ndarray]:
    arrays = _run_arrays()
    meta = json.loads(str(arrays["metadata"]))
    for key, value in changes.items():
        if key in arrays:
            arrays[key] = value  # type: ignore[assignment]
        else:
            meta[key] = value
    if not isinstance(arrays["metadata"], np.ndarray) or arrays["metadata"].dtype.kind != "U":
        return arrays
    arrays["metadata"] = np.array(json.dumps(meta))
    return arrays


def _with_meta_text(text: str) -> dict[str, np.ndarray]:
    return dict(_run_arrays(), metadata=np.array(text))


def _deflate(data: bytes, flush: int = zlib.Z_FINISH) -> bytes:
    c = zlib.compressobj(9, zlib.DEFLATED, -15)  # raw deflate, as in a zip member
    return c.compress(data) + c.flush(flush)


def _write_zip(path: Path, members: list[tuple[str, bytes, int, int]]) -> None:
    """A zip of already-deflated members (name, deflated data, CRC-32, inflated size), written
    field by field so a member can declare any inflated size (ZIP64 from 4 GiB on)."""
    local, central = bytearray(), bytearray()
    for name, data, crc, size in members:
        big = size >= 0xFFFFFFFF
        extra = struct.pack("<HHQ", 1, 8, size) if big else b""
        fields = struct.pack(
            "<HHHHHIII", 45, 0, 8, 0, 0x21, crc, len(data), 0xFFFFFFFF if big else size
        )
        n = name.encode()
        central += struct.pack("<IH", 0x02014B50, 45) + fields
        central += struct.pack("<HHHHHII", len(n), len(extra), 0, 0, 0, 0, len(local)) + n + extra
        local += struct.pack("<I", 0x04034B50) + fields + struct.pack("<HH", len(n), len(extra))
        local += n + extra + data
    count = len(members)
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, count, count, len(central), len(local), 0)
    path.write_bytes(bytes(local + central + end))


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _zip_bomb(path: Path) -> None:
    """A run file of 8.5 MB whose tau.npy inflates to 8 GiB of zeros, shape (2**29, 2).

    1 MiB of zeros deflates to ~1 kB; the same flushed block repeated 8192 times is a valid
    deflate stream. Its CRC is not that of the 8 GiB (computing it takes seconds): a reader
    that inflates the whole member only finds out after filling the array."""
    members = [(f"{k}.npy", _npy(a)) for k, a in _run_arrays().items() if k != "tau"]
    rows = [(name, _deflate(raw), zlib.crc32(raw), len(raw)) for name, raw in members]
    header = io.BytesIO()
    npformat.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (2**29, 2)}
    )
    head = header.getvalue()
    zeros = _deflate(bytes(1 << 20), zlib.Z_FULL_FLUSH)
    data = _deflate(head, zlib.Z_FULL_FLUSH) + zeros * 8192 + b"\x03\x00"
    rows.append(("tau.npy", data, zlib.crc32(head), len(head) + (8 << 30)))
    _write_zip(path, rows)


def _array_twice(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as zf:
        for k, a in _run_arrays().items():
            zf.writestr(f"{k}.npy", _npy(a))
        with pytest.warns(UserWarning, match="Duplicate name"):
            zf.writestr("t.npy", _npy(np.linspace(5.0, 6.0, _N)))


#: case -> (the file's arrays, or a function writing the file; what the InputError says)
BAD_RUN_FILES: dict[str, tuple[object, tuple[str, ...]]] = {
    "metadata_not_a_mapping": (_with_meta_text("[1, 2]"), ("metadata is a JSON list, not a",)),
    "metadata_not_json": (_with_meta_text('{"robot": '), ("metadata is not valid JSON",)),
    "metadata_nested_deep": (_with_meta_text("[" * 100_000), ("nested too deeply",)),
    "metadata_not_a_string": (_with(metadata=np.zeros(3)), ("metadata must be one JSON string",)),
    "object_array": (
        _with(q=np.array([[0.0, "x"]] * _N, dtype=object)),
        ("array 'q' holds Python objects (dtype object)", "not unpickled"),
    ),
    "integer_array": (
        _with(tau=np.zeros((_N, 2), dtype=np.int64)),
        ("array 'tau' is int64; a run's arrays are float64",),
    ),
    "t_two_dimensional": (
        _with(t=np.linspace(0.0, 1.0, _N)[:, None]),
        ("t must be a 1-D array of N >= 1 times [s], got shape (11, 1)",),
    ),
    "empty_run": (
        _with(**{k: np.zeros((0, 2)) for k in RUN_ARRAYS if k != "t"}, t=np.zeros(0)),
        ("t must be a 1-D array of N >= 1 times [s], got shape (0,)",),
    ),
    "t_and_q_lengths_differ": (
        _with(q=np.zeros((_N - 1, 2))),
        ("array 'q' has 10 samples, t has 11",),
    ),
    "joint_counts_differ": (_with(xi=np.zeros((_N, 3))), ("array 'xi' has 3 joints, q has 2",)),
    "joint_names_mismatch": (
        _with(joint_names=["a", "b", "c"]),
        ("metadata joint_names must list the arrays' 2 joints",),
    ),
    "nan_time": (
        _with(t=np.where(np.arange(_N) == 4, np.nan, np.linspace(0.0, 1.0, _N))),
        ("t is not finite at sample 4",),
    ),
    "time_not_increasing": (
        _with(t=np.array([0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.5, 0.7, 0.8, 0.9, 1.0])),
        ("t does not increase at sample 6: t = 0.5 s after 0.5 s",),
    ),
    "locked_joints_not_a_mapping": (
        _with(locked_joints=["joint3"]),
        ("metadata locked_joints must be a mapping {joint: value [rad or m]}",),
    ),
    "locked_joint_not_a_number": (
        _with(locked_joints={"joint3": "zero", "joint4": True}),
        ("locked_joints['joint3'] = 'zero' is not a finite", "locked_joints['joint4'] = True"),
    ),
    "success_not_boolean": (_with(success="no"), ("metadata success must be true or false",)),
    "array_twice": (_array_twice, ("the archive holds t.npy twice",)),
    "zip_bomb": (
        _zip_bomb,
        ("array 'tau' declares shape (536870912, 2) of float64 (8 GiB)", "over the 2 GiB"),
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_RUN_FILES))
def test_load_run_validates_untrusted_files(tmp_path: Path, case: str) -> None:
    """Each bad run file is one InputError naming the file and the fault, found with no large
    allocation (the 8 GiB member is refused from its header)."""
    content, expected = BAD_RUN_FILES[case]
    path = tmp_path / "run.npz"
    if callable(content):
        content(path)
    else:
        np.savez(path, **content)  # type: ignore[arg-type]
    assert path.stat().st_size < 10_000_000
    tracemalloc.start()
    try:
        with pytest.raises(InputError) as info:
            load_run(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    msg = str(info.value)
    assert msg.startswith(f"{path}: ")
    for part in expected:
        assert part in msg, f"{part!r} not in {msg!r}"
    assert peak < 64 << 20, f"{peak / 2**20:.0f} MiB allocated to refuse the file"
    np.savez(path, **_run_arrays())  # the same file, untampered, loads
    run = load_run(path)
    np.testing.assert_array_equal(run.q, np.outer(np.linspace(0.0, 1.0, _N), [1.0, -2.0]))
    assert run.metadata["locked_joints"] == {"joint3": 0.5} and run.success is True


# ----------------------------------------------------------------------------------------------
# The live viewer when a page leaves during the first scene push


def _abort_after_handshake(port: int) -> None:
    """Open /ws by hand, then reset the connection (as a killed browser tab does)."""
    key = base64.b64encode(os.urandom(16)).decode()
    request = (
        f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://127.0.0.1:{port}\r\n"
        f"Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
        "Sec-WebSocket-Version: 13\r\n\r\n"
    )
    with socket.create_connection(("127.0.0.1", port), timeout=5.0) as sock:
        sock.sendall(request.encode())
        assert sock.recv(12) == b"HTTP/1.1 101"
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))


def test_viewer_quiet_when_a_page_leaves_early(
    arm2: bt.Robot, paper_gains: bt.Gains, caplog: pytest.LogCaptureFixture
) -> None:
    """20 pages closing at once and 20 connections reset mid-push log nothing; the server then
    serves the whole scene to the next page."""
    import tornado.httpclient
    import tornado.websocket

    from boundtrack import viewer

    run = bt.simulate(
        bt.make_controller("liu_zhu", arm2, paper_gains), bt.paper_trajectory(), 1.0, rate=200
    )
    scene = viewer.build_scene(run)
    caplog.set_level(logging.INFO)
    with viewer.ReplayServer(scene, port=0) as server:
        origin = {"Origin": f"http://127.0.0.1:{server.port}"}
        req = tornado.httpclient.HTTPRequest(f"ws://127.0.0.1:{server.port}/ws", headers=origin)

        async def leave_at_once() -> None:
            for _ in range(20):
                conn = await tornado.websocket.websocket_connect(req)
                conn.close()
                await asyncio.sleep(0.01)

        async def whole_scene() -> list[bytes]:
            conn = await tornado.websocket.websocket_connect(req)
            got = [await asyncio.wait_for(conn.read_message(), 5.0) for _ in scene.messages()]
            conn.close()
            return got  # type: ignore[return-value]

        asyncio.run(leave_at_once())
        for _ in range(20):
            _abort_after_handshake(server.port)
        time.sleep(0.5)  # the server thread finds the closed connections
        assert asyncio.run(whole_scene()) == scene.messages()
        deadline = time.monotonic() + 5.0
        while server.clients and time.monotonic() < deadline:
            time.sleep(0.05)
        left = server.clients  # pages the server still counts as connected
    gc.collect()  # asyncio reports a failed write nobody retrieved when its task is collected
    noisy = [
        f"{r.name}: {r.getMessage()}"
        for r in caplog.records
        if r.levelno >= logging.WARNING or r.exc_info
    ]
    assert noisy == []
    assert left == 0


# ----------------------------------------------------------------------------------------------
# --scheduler: an address where no Dask scheduler answers

_SWEEP = """
[sweep]
name = "probe"
samples = 1
seed = 1
batch_size = 1

[setup]
robot = "direct_drive_2dof"
duration = 0.1

[base]
kp = [4.5, 4.0]
kd = [1.5, 0.5]
ke = [3.0, 2.0]
kxi = "ke"
"""


class _Dashboard(http.server.BaseHTTPRequestHandler):
    """An HTTP server where a scheduler was expected (its dashboard port, say)."""

    def do_GET(self) -> None:
        self.send_response(200)
        self.end_headers()
        self.wfile.write(b"dashboard")

    def log_message(self, format: str, *args: object) -> None:  # noqa: A002
        pass


def test_scheduler_that_is_not_a_dask_scheduler(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """A bad URL exits 2; a peer that accepts and never answers, and an HTTP server, exit 3
    naming the address and what answered, within the connect timeout; no folder is made."""
    from boundtrack.cli.main import main
    from boundtrack.sweep import runner

    timeout = 2.0  # [s]
    monkeypatch.setattr(runner, "CONNECT_TIMEOUT", timeout)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(_SWEEP)
    silent = socket.socket()  # accepts (the kernel completes the handshake) and never answers
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    web = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Dashboard)
    threading.Thread(target=web.serve_forever, daemon=True).start()
    quiet, http_port = silent.getsockname()[1], web.server_address[1]
    cases = [
        ("not a url", 2, "--scheduler 'not a url': not an address"),
        (f"tcp://127.0.0.1:{quiet}", 3, f"127.0.0.1:{quiet} accepted the connection but never "),
        (
            f"tcp://127.0.0.1:{http_port}",
            3,
            f"an HTTP server answered at 127.0.0.1:{http_port} ('HTTP/1.0 200 OK')",
        ),
    ]
    try:
        for i, (address, status, needle) in enumerate(cases):
            out = tmp_path / f"out{i}"
            argv = ["sweep", str(sweep), "--out", str(out), "--scheduler", address, "--no-progress"]
            code: list[int] = []
            start = time.monotonic()
            cli = threading.Thread(target=lambda a=argv, c=code: c.append(main(a)), daemon=True)
            cli.start()
            cli.join(timeout + 3.0)
            elapsed = time.monotonic() - start
            assert not cli.is_alive(), f"--scheduler {address}: still waiting after {elapsed:.0f} s"
            err = capsys.readouterr().err
            assert code == [status], err
            assert err.startswith("boundtrack sweep: error: ") and needle in err, err
            assert len(err.splitlines()) == 1 and "Traceback" not in err
            assert not out.exists()  # refused before the sweep's folder is made
    finally:
        silent.close()
        web.shutdown()
        web.server_close()


# ----------------------------------------------------------------------------------------------
# Two sweeps on one folder

#: A sweep's lock held by another process until it is killed.
_HOLD_SWEEP_LOCK = """
import sys, time
from boundtrack.sweep.store import SweepStore
with SweepStore(sys.argv[1], "fingerprint", "probe", 1).locked():
    print("holding", flush=True)
    time.sleep(120)
"""
#: A process that has locked .lock and not written its PID (yet): the file is empty.
_HOLD_EMPTY_LOCK = """
import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
fcntl.flock(fd, fcntl.LOCK_EX)
print("holding", flush=True)
time.sleep(120)
"""


def _hold(code: str, arg: Path) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(arg)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "holding"
    return proc


def test_sweep_folder_lock_is_an_os_lock(tmp_path: Path) -> None:
    """The lock is held while its holder lives, whatever .lock contains, and released by the
    kernel when the holder is killed; a PID left in the file holds nothing."""
    from boundtrack.errors import ConfigError
    from boundtrack.sweep.store import SweepStore

    out = tmp_path / "sweep"
    lock = out / ".lock"
    refused = rf"^{re.escape(str(out))}: another sweep is writing this folder \({{}} holds its lock"
    procs: list[subprocess.Popen] = []
    try:
        holder = _hold(_HOLD_SWEEP_LOCK, out)
        procs.append(holder)
        with pytest.raises(ConfigError, match=refused.format(f"process {holder.pid}")):
            with SweepStore(out, "fingerprint", "probe", 1).locked():
                pass
        holder.kill()  # SIGKILL: no clean-up runs, the kernel drops the lock
        holder.wait(30)
        with SweepStore(out, "fingerprint", "probe", 1).locked():
            assert lock.read_text() == f"{os.getpid()}\n"
        assert lock.read_text() == ""  # released: no PID left for anyone to misread

        bystander = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
        procs.append(bystander)
        lock.write_text(str(bystander.pid))  # a live process that holds no lock
        with SweepStore(out, "fingerprint", "probe", 1).locked():
            pass

        lock.write_text("")
        early = _hold(_HOLD_EMPTY_LOCK, lock)  # locked, its PID not written yet
        procs.append(early)
        with pytest.raises(ConfigError, match=refused.format("a process")):
            with SweepStore(out, "fingerprint", "probe", 1).locked():
                pass
        early.kill()
        early.wait(30)
        assert lock.read_text() == ""
        with SweepStore(out, "fingerprint", "probe", 1).locked():  # empty and unheld: free
            pass
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
