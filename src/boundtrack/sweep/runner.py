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
  URDF under the same path.

Each finished batch is written at once, atomically, so an interrupted sweep (Ctrl-C, SIGTERM,
SIGKILL, a lost node) loses at most the batches in flight; running the same command again
computes only the missing members, and the final table equals that of an uninterrupted run
because every member is a deterministic function of the sweep file (its noise included).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from .._version import __version__
from ..errors import BoundtrackError, InputError, MissingDependencyError
from .evaluate import context, evaluate_batch, member_factory
from .spec import Member, SweepSpec
from .store import SweepStore

#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 10.0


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
    wall_time: float = 0.0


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
    spec: SweepSpec, batches: list[list[Member]], workers: int
) -> Iterator[list[dict[str, object]]]:
    if workers == 0 or not batches:
        for b in batches:
            yield evaluate_batch(spec, b)
        return
    n = max(1, min(workers, len(batches)))
    pool = ProcessPoolExecutor(
        n,
        mp_context=mp.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        futures = [pool.submit(evaluate_batch, spec, b) for b in batches]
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


def _run_dask(
    spec: SweepSpec, batches: list[list[Member]], address: str
) -> Iterator[list[dict[str, object]]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise MissingDependencyError("distributed", "sweep") from None
    try:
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
        fp = spec.fingerprint()
        futures = [
            client.submit(
                evaluate_batch,
                spec,
                b,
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


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    report: bool = True,
) -> SweepResult:
    """Run (or resume) ``spec`` into folder ``out``; write results.parquet, summary.md, plots."""
    from tqdm import tqdm

    start = time.perf_counter()
    if workers is None:
        workers = os.cpu_count() or 1
    if workers < 0:
        raise InputError(f"--workers must be >= 0 (0: run in this process), got {workers}")
    factory = member_factory(spec)
    members = factory.all()
    store = SweepStore(out, spec.fingerprint(), spec.name, len(members))
    with store.locked():
        store.open()
        done = store.done()
        todo = [m for m in members if m.index not in done]
        batches = batches_of(members, spec.batch_size, done)
        bar = tqdm(
            total=len(members),
            initial=len(members) - len(todo),
            unit="member",
            desc=spec.name,
            disable=not progress,
            mininterval=0.5,
            smoothing=0.1,
            file=sys.stderr,
        )
        computed = 0
        restore = _sigterm_as_interrupt()
        source = (
            _run_dask(spec, batches, scheduler) if scheduler else _run_local(spec, batches, workers)
        )
        try:
            for rows in source:
                store.write_part(rows)
                computed += len(rows)
                bar.update(len(rows))
        except KeyboardInterrupt:
            bar.close()
            left = len(todo) - computed
            print(
                f"boundtrack sweep: stopped with {len(members) - left} of {len(members)} members "
                f"saved in {store.out}; run the same command to compute the other {left}",
                file=sys.stderr,
            )
            raise
        finally:
            source.close()  # stops the worker processes or cancels the cluster's tasks now
            bar.close()
            if restore is not None:
                signal.signal(signal.SIGTERM, restore)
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
            from .report import write_report

            result.files += write_report(result, factory)
    result.wall_time = time.perf_counter() - start
    return result
