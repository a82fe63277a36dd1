"""The study's figures drawn in a second process while the runs simulate (``boundtrack reproduce``).

The drawing (matplotlib's import, five figures, ~1.5 s) needs no integrator and the runs
(scipy's import, five simulations, ~1.3 s) no matplotlib: on two cores they overlap. The
process is forked before the simulator is imported; each run is sent to it as it ends
(:func:`~boundtrack.paper.study.run_study`'s ``done``), and it draws each figure as soon as the
runs it shows have come (:func:`~boundtrack.paper.figures.render_figures`), so only the last
figure waits for the last run. It returns PNG bytes: every file is still written by the calling
process, as one drawn in-process would be (the same bytes). Where a fork is not safe or not
useful (no ``fork``, one core, other threads running) :func:`start` gives None and the figures
are drawn in-process after the runs.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import sys
import threading
import traceback
from collections.abc import Iterator
from typing import Any

from ..sim.run import Run
from .figures import RunKey


def available() -> bool:
    """Whether figures may be drawn in a forked process here: Linux (fork is safe with the
    libraries loaded; macOS's is not), two cores or more, and no thread besides this one (a
    fork copies only the calling thread, and a lock another holds would stay held)."""
    return (sys.platform.startswith("linux") and (os.cpu_count() or 1) > 1
            and threading.active_count() == 1)


class FigureProcess:
    """A forked process drawing fig1 ... fig5 from the runs :meth:`send` gives it."""

    def __init__(self) -> None:
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=_serve, args=(child, self._conn), daemon=True,
                                    name="boundtrack-figures")
        self._process.start()
        child.close()
        self._result: tuple[str, Any] | None = None

    def send(self, key: RunKey, run: Run) -> None:
        """One run of the study, as it ends (to a process that has died, nothing: :meth:`pngs`
        says so; a broken pipe here would read as the command's reader gone away)."""
        with contextlib.suppress(OSError):
            self._conn.send((key, run))

    def pngs(self) -> dict[str, bytes]:
        """{"fig1": PNG, ...}, once every run is sent (waits for the drawing to end); the
        drawing's error, if it failed (an OSError as a RuntimeError: it is not the disk's)."""
        if self._result is None:
            try:
                self._conn.send(None)  # no more runs
                self._result = self._conn.recv()
            except (EOFError, OSError):
                self._result = ("error", RuntimeError(
                    f"the process drawing the figures ended without them (exit status "
                    f"{self._wait()})"))
            self._wait()
        status, value = self._result
        if status == "error":
            if isinstance(value, OSError):
                raise RuntimeError(f"drawing the figures failed: {value}") from value
            raise value
        return value

    def close(self) -> None:
        """End the process if it still runs (the study failed or was interrupted)."""
        if self._process.is_alive():
            self._process.terminate()
        self._wait()
        self._conn.close()

    def _wait(self) -> int | None:
        self._process.join(timeout=5.0)
        return self._process.exitcode


def start() -> FigureProcess | None:
    """A :class:`FigureProcess`, or None where :func:`available` says no."""
    return FigureProcess() if available() else None


class _Inbox:
    """The runs from the caller, read from the pipe by a thread of their own as they come.

    Read only when a figure needs the next run, a run ~1 MB long would stay in the pipe (64 kB)
    and hold the caller's :meth:`FigureProcess.send` (its next simulation) until this process
    ends the figure it is drawing."""

    def __init__(self, conn: Any) -> None:
        self._conn = conn
        self._items: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._read, name="boundtrack-figure-runs",
                                        daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            while True:
                item = self._conn.recv()
                self._items.put(("run", item))
                if item is None:  # the caller's end of runs
                    return
        except BaseException as exc:  # noqa: BLE001 (raised where the runs are taken)
            self._items.put(("error", exc))

    def _take(self) -> Any:
        kind, item = self._items.get()
        if kind == "error":
            raise item
        return item

    def runs(self) -> Iterator[Any]:
        """(key, run) pairs until the caller's end of runs."""
        while (item := self._take()) is not None:
            yield item

    def end(self) -> None:
        """The caller's end of runs, after the last run the figures needed (none may follow)."""
        if self._take() is not None:
            raise RuntimeError("more runs than the figures show")


def _serve(conn: Any, parent_end: Any) -> None:
    """The forked process: runs in, PNGs (or the error) out."""
    parent_end.close()  # so that this end sees EOF when the caller goes away
    try:
        from .figures import render_figures

        inbox = _Inbox(conn)
        pngs = dict(render_figures(inbox.runs()))
        inbox.end()
        conn.send(("ok", pngs))
    except (KeyboardInterrupt, EOFError, BrokenPipeError):
        pass  # interrupted, or the caller is gone: nobody waits for the figures
    except BaseException as exc:  # noqa: BLE001 (the caller raises it)
        try:
            conn.send(("error", exc))
        except Exception:  # noqa: BLE001 (an exception that does not pickle: its text)
            conn.send(("error", RuntimeError("".join(traceback.format_exception(exc)))))
    finally:
        conn.close()
