"""Running a sweep: batches on local worker processes or an existing Dask cluster, resumable.

:func:`run_sweep` builds the members, skips those already on disk (see
:mod:`boundtrack.sweep.store`), cuts the rest into batches of ``[sweep] batch_size`` members and
sends each batch to one call of :func:`~boundtrack.sweep.evaluate.evaluate_batch`:

- ``workers = 0``: in this process, one batch after the other;
- ``workers = N`` (default: the number of CPUs): N local worker processes (``spawn``ed; each
  ignores Ctrl-C, which the parent handles, and exits by itself when the parent dies, SIGKILL
  included);
- ``scheduler = ADDRESS``: tasks on the Dask distributed cluster whose scheduler listens at
  ADDRESS (``tcp://host:8786``); its workers must have boundtrack installed and reach the robot's
  URDF under the same path. The address is probed first (TCP, then Dask's handshake and an
  identity request, within :data:`CONNECT_TIMEOUT`), so a peer that is not a Dask scheduler is
  named instead of waited for.

Each finished batch is written at once, atomically, so an interrupted sweep (Ctrl-C, SIGTERM,
SIGKILL, a lost node) loses at most the batches in flight; running the same command again
computes only the missing members, and the final table equals that of an uninterrupted run
because every member is a deterministic function of the sweep's inputs (its noise included):
the sweep file, the contents of its URDF and CSV files and the package versions
(:mod:`boundtrack.sweep.inputs`). Those are recorded with every part and checked on resuming
(a changed input is named and the folder refused) and by every batch (a file edited while the
sweep runs, or a cluster worker seeing other files or versions, stops the sweep).
"""

from __future__ import annotations

import asyncio
import multiprocessing as mp
import os
import re
import shutil
import signal
import socket
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from .._io import check_output
from .._progress import progress_bar
from .._version import __version__
from ..errors import BoundtrackError, InputError, MissingDependencyError
from .budget import check_size, check_workers
from .evaluate import context, evaluate_batch, member_factory
from .inputs import Inputs, fingerprint_of
from .report import write_report
from .result import SweepResult
from .spec import Member, MemberFactory, SweepSpec, load_sweep
from .store import SweepStore

#: Seconds to wait for a Dask scheduler to answer: the TCP connection, then Dask's handshake and
#: an identity request (three quarters of it), then a look at what else answered (the rest).
CONNECT_TIMEOUT = 10.0
#: The port a Dask scheduler listens on unless started with --port (its dashboard is on 8787).
DASK_PORT = 8786
_HOST = re.compile(r"[\w.:%-]+")


def batches_of(
    members: Sequence[Member], size: int, done: set[int] | None = None
) -> list[list[Member]]:
    """The batches still to run: members k*size ... (k+1)*size - 1 form batch k, always.

    Batches are fixed blocks of member indices (``[sweep] batch_size`` is part of the sweep's
    fingerprint), so a member is simulated with the same companions in every run, resumed or
    not, local or on Dask: the batched simulator's last bits cannot depend on how a sweep was
    interrupted. Members in ``done`` are left out.
    """
    done = done or set()
    out = []
    for i in range(0, len(members), size):
        block = [m for m in members[i : i + size] if m.index not in done]
        if block:
            out.append(block)
    return out


# -- local worker processes ----------------------------------------------------------------------


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


def _worker_init(parent: int) -> None:
    """Worker set-up: leave Ctrl-C to the parent; die with it (it may be SIGKILLed)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _run_local(
    spec: SweepSpec, batches: list[list[Member]], workers: int, inputs: Inputs
) -> Iterator[list[dict[str, object]]]:
    if workers == 0 or not batches:
        for b in batches:
            yield evaluate_batch(spec, b, inputs)
        return
    n = max(1, min(workers, len(batches)))
    pool = ProcessPoolExecutor(
        n,
        mp_context=mp.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        futures = [pool.submit(evaluate_batch, spec, b, inputs) for b in batches]
        for fut in as_completed(futures):
            try:
                rows = fut.result()
            except BrokenProcessPool:
                raise BoundtrackError(
                    "a worker process died (killed from outside, or out of memory: try a smaller "
                    "[sweep] batch_size); the finished batches are saved: run the same command "
                    "to compute the rest"
                ) from None
            yield rows
    finally:
        # stop at once: running batches are dropped (their members are not saved, so a resumed
        # sweep computes them), queued ones cancelled
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(10)


# -- Dask ----------------------------------------------------------------------------------------


def _scheduler_endpoint(address: str) -> tuple[str, str, int | None]:
    """(scheme, host, port) of a ``--scheduler`` address (port None for schemes other than
    tcp:// and tls://); an :class:`InputError` when it is not an address."""
    try:
        from distributed.comm.addressing import parse_address, parse_host_port
        from distributed.comm.registry import backends
    except ImportError:
        raise MissingDependencyError("distributed", "sweep") from None
    hint = f"give tcp://HOST:PORT (a Dask scheduler listens on port {DASK_PORT} by default)"
    text = str(address)
    if not text or any(c.isspace() for c in text):
        raise InputError(f"--scheduler {address!r}: not an address (empty or with spaces); {hint}")
    try:
        scheme, loc = parse_address(text)
    except ValueError as exc:
        raise InputError(f"--scheduler {address!r}: not an address ({exc}); {hint}") from None
    if scheme not in backends:
        raise InputError(
            f"--scheduler {address!r}: {scheme}:// is not a Dask protocol (known: "
            f"{', '.join(sorted(backends))}); {hint}"
        )
    if scheme not in ("tcp", "tls"):
        return scheme, loc, None
    try:
        host, port = parse_host_port(loc, DASK_PORT)
    except ValueError as exc:
        raise InputError(f"--scheduler {address!r}: not HOST:PORT ({exc}); {hint}") from None
    if not host or not _HOST.fullmatch(host):
        raise InputError(f"--scheduler {address!r}: no valid host name in it; {hint}")
    if not 0 < int(port) < 65536:
        raise InputError(f"--scheduler {address!r}: port {port} is not in 1..65535; {hint}")
    return scheme, host, int(port)


async def _ask_identity(address: str, timeout: float) -> object:
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _dask_identity(address: str, timeout: float) -> str | None:
    """The type a Dask server at ``address`` says it is ("Scheduler", "Worker", ...), or None
    when the peer does not complete Dask's handshake and identity request in ``timeout`` [s].

    Asked from a thread of its own, with its own event loop and a hard deadline: a peer speaking
    another protocol can leave Dask's reader waiting for a message length read from its bytes.
    """
    answer: list[object] = []

    def ask() -> None:
        try:
            answer.append(asyncio.run(asyncio.wait_for(_ask_identity(address, timeout), timeout)))
        except Exception as exc:  # any failure means: not a Dask server that answers
            answer.append(exc)

    thread = threading.Thread(target=ask, name="boundtrack-dask-probe", daemon=True)
    thread.start()
    thread.join(timeout + 1.0)
    reply = answer[0] if answer else None
    if isinstance(reply, dict) and isinstance(reply.get("type"), str):
        return reply["type"]
    return None


def _what_answered(host: str, port: int, timeout: float) -> str:
    """What listens at ``host:port`` when Dask's handshake got no answer: HTTP, other bytes, or
    nothing (an HTTP request is sent, since an HTTP server waits for one before it speaks)."""
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.sendall(f"GET / HTTP/1.0\r\nHost: {host}:{port}\r\n\r\n".encode())
            first = sock.recv(256)
    except TimeoutError:
        first = None
    except OSError as exc:
        return f"{host}:{port} accepted the connection, then failed ({exc.strerror or exc})"
    if first is None:
        return (
            f"{host}:{port} accepted the connection but never answered Dask's handshake (nor "
            "an HTTP request)"
        )
    if not first:
        return f"{host}:{port} accepted the connection and closed it without answering"
    if first.startswith(b"HTTP/"):
        status = first.split(b"\r\n", 1)[0].decode("latin-1")
        return (
            f"an HTTP server answered at {host}:{port} ({status!r}), not a Dask scheduler (a "
            f"scheduler's dashboard is HTTP, usually on port 8787; the scheduler on {DASK_PORT})"
        )
    return f"{host}:{port} answered {first[:32]!r}, which is not Dask's protocol"


def _probe_scheduler(address: str) -> None:
    """Check that a Dask scheduler answers at ``address``, in about :data:`CONNECT_TIMEOUT` [s].

    A malformed address, or nothing listening there, is an :class:`InputError` (exit 2); a peer
    that accepts and is not a Dask scheduler (silent, HTTP, a worker) a :class:`BoundtrackError`
    (exit 3) naming the address and what answered.
    """
    scheme, host, port = _scheduler_endpoint(address)
    if port is not None:
        try:
            socket.create_connection((host, port), timeout=CONNECT_TIMEOUT).close()
        except OSError as exc:
            raise InputError(
                f"--scheduler {address}: no Dask scheduler answered within "
                f"{CONNECT_TIMEOUT:g} s ({exc.strerror or exc}); start one with `dask "
                f"scheduler` and workers with `dask worker {address}`, or check the address"
            ) from None
    if scheme == "tls":
        return  # its handshake needs the cluster's certificates, which Client is given
    kind = _dask_identity(address, 0.75 * CONNECT_TIMEOUT)
    if kind == "Scheduler":
        return
    if kind is not None:
        what = f"a Dask {kind} answered, not the scheduler"
    elif port is not None:
        what = _what_answered(host, port, 0.25 * CONNECT_TIMEOUT)
    else:
        what = f"nothing answered Dask's handshake within {0.75 * CONNECT_TIMEOUT:g} s"
    raise BoundtrackError(
        f"--scheduler {address}: {what}; give the address of a Dask scheduler (tcp://HOST:PORT, "
        f"port {DASK_PORT} unless it was started with --port)"
    )


def _run_dask(
    spec: SweepSpec, batches: list[list[Member]], address: str, inputs: Inputs
) -> Iterator[list[dict[str, object]]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise MissingDependencyError("distributed", "sweep") from None
    try:  # the address was probed (_probe_scheduler): a Dask scheduler answered there
        client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(
            f"--scheduler {address}: no Dask scheduler answered within {CONNECT_TIMEOUT:g} s "
            f"({exc}); start one with `dask scheduler` and workers with `dask worker {address}`, "
            "or check the address"
        ) from None
    futures = []
    try:
        if not client.scheduler_info().get("workers"):
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
            except TimeoutError:
                raise InputError(
                    f"--scheduler {address}: the scheduler has no worker; start one with "
                    f"`dask worker {address}`"
                ) from None
        fp = fingerprint_of(inputs)
        futures = [
            client.submit(
                evaluate_batch,
                spec,
                b,
                inputs,
                pure=False,
                key=f"boundtrack-sweep-{fp}-{b[0].index}-{b[-1].index}",
            )
            for b in batches
        ]
        for fut in dask_completed(futures, loop=client.loop):
            try:
                rows = fut.result()
            except ImportError as exc:
                raise BoundtrackError(
                    f"a Dask worker of {address} could not import {exc.name or exc}: install "
                    f"boundtrack {__version__} with its sweep extra on every worker"
                ) from None
            yield rows
    finally:
        if futures:
            client.cancel(futures)
        client.close()


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _sigterm_as_interrupt():  # type: ignore[no-untyped-def]
    """Treat SIGTERM as Ctrl-C while the sweep runs (workers stopped, saved batches kept);
    returns the handler to restore, or None off the main thread (signals cannot be set there)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _interrupt)


# -- the sweep -----------------------------------------------------------------------------------


def _store_rows(source, store: SweepStore, total: int, todo: int, name: str,  # noqa: ANN001
                progress: bool) -> int:
    """Write each batch of rows ``source`` yields as a part, with a progress bar; on Ctrl-C or
    SIGTERM say how many members are saved and how to go on. Returns the members computed."""
    bar = progress_bar(total, "members", initial=total - todo, desc=name,
                       disable=not progress, mininterval=0.5, smoothing=0.1, file=sys.stderr)
    computed = 0
    restore = _sigterm_as_interrupt()
    try:
        for rows in source:
            store.write_part(rows)
            computed += len(rows)
            bar.update(len(rows))
    except KeyboardInterrupt:
        bar.close()
        left = todo - computed
        print(
            f"boundtrack sweep: stopped with {total - left} of {total} members "
            f"saved in {store.out}; run the same command to compute the other {left}",
            file=sys.stderr,
        )
        raise
    finally:
        source.close()  # stops the worker processes or cancels the cluster's tasks now
        bar.close()
        if restore is not None:
            signal.signal(signal.SIGTERM, restore)
    return computed


def run_sweep(
    spec: SweepSpec | str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    report: bool = True,
    yes: bool = False,
) -> SweepResult:
    """Run (or resume) ``spec`` into folder ``out``; write results.parquet, summary.md, plots.

    A very large sweep (:mod:`boundtrack.sweep.budget`: more than a million members, or more
    than an hour estimated on this machine) is refused with the estimate unless ``yes``.
    ``spec`` may be the path of a sweep file (read by :func:`load_sweep`)."""
    start = time.perf_counter()
    if isinstance(spec, (str, os.PathLike)):
        spec = load_sweep(spec)
    elif not isinstance(spec, SweepSpec):
        raise InputError(f"run_sweep takes a sweep (boundtrack.sweep.load_sweep(PATH)) or the "
                         f"path of a sweep file, got {type(spec).__name__} {spec!r:.40}")
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise InputError(f"--workers must be a whole number >= 0 (0: run in this process), got "
                         f"{workers!r}")
    check_output(out, "--out", kind="folder")  # before the scheduler and the folder
    for name in ("results.parquet",) + (("summary.md",) if report else ()):
        check_output(Path(out) / name, "--out")  # not found a folder after every member ran
    if scheduler is not None:
        _probe_scheduler(scheduler)  # before the folder is touched
    factory = member_factory(spec)
    check_size(spec, factory, max(1, workers) if scheduler is None else 1, yes)
    if scheduler is None:  # before the folder is touched
        check_workers(workers, -(-spec.size // spec.batch_size), os.cpu_count() or 1, yes)
    members = factory.all()
    inputs = spec.inputs()  # checked again by every batch (evaluate_batch)
    store = SweepStore(out, fingerprint_of(inputs), spec.name, len(members), inputs)
    store.check()  # a folder of other inputs is refused before its lock is touched
    before = set(store.out.iterdir()) if store.out.is_dir() else None
    try:
        result = _compute(spec, store, factory, members, inputs, scheduler, workers, progress,
                          report)
    except Exception:
        if not store.part_files():  # nothing computed: nothing of this run left behind
            _remove_new(store.out, before)
        raise
    result.wall_time = time.perf_counter() - start
    return result


def _remove_new(folder: Path, before: set[Path] | None) -> None:
    """Remove ``folder`` (``before`` None: it did not exist) or what it holds that is not in
    ``before``."""
    if before is None:
        shutil.rmtree(folder, ignore_errors=True)
        return
    for p in set(folder.iterdir()) - before:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)


def _compute(spec: SweepSpec, store: SweepStore, factory: MemberFactory, members: list[Member],
             inputs: Inputs, scheduler: str | None, workers: int, progress: bool, report: bool
             ) -> SweepResult:
    """The members not yet in ``store``, computed and stored under its lock; the results
    table and (with ``report``) the report written."""
    with store.locked():
        store.open()
        done = store.done()
        for note in store.notes:
            print(f"boundtrack sweep: {note}", file=sys.stderr)
        todo = [m for m in members if m.index not in done]
        batches = batches_of(members, spec.batch_size, done)
        source = (
            _run_dask(spec, batches, scheduler, inputs)
            if scheduler is not None
            else _run_local(spec, batches, workers, inputs)
        )
        computed = _store_rows(source, store, len(members), len(todo), spec.name, progress)
        table = store.table()
        missing = sorted(set(m.index for m in members) - set(table["member"].tolist()))
        if missing:  # pragma: no cover - every batch above wrote its part
            raise RuntimeError(f"members {missing[:10]} have no result")
        files = [store.write_results(table)]
        result = SweepResult(
            spec=spec,
            out=store.out,
            table=table,
            effort_limit=context(spec).robot.effort_limit.copy(),
            files=files,
            computed=computed,
            reused=len(members) - len(todo),
        )
        if report:
            result.files += write_report(result, factory)
    return result
