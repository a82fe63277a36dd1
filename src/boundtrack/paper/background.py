"""The study's figures, drawn in two processes while the runs simulate (``boundtrack reproduce``).

The drawing (matplotlib's import, five figures of ~0.3 s each) needs no integrator and the runs
(scipy's import, five simulations) no matplotlib, so they overlap. A first process is forked
before the simulator is imported; it imports matplotlib, draws fig1 (which shows no run) and
then forks a second, which inherits matplotlib, its fonts and its mathtext parser, so they are
loaded once. Each draws a group of figures (:data:`GROUPS`); each run is sent, as it ends
(:func:`~boundtrack.paper.study.run_study`'s ``done``), to the processes whose figures show it,
by a thread of the caller's (a run is ~1 MB, more than a pipe holds, and the process it goes
to may still be importing), and each figure is drawn as soon as its runs have come
(:func:`~boundtrack.paper.figures.render_figures`), so the last figures, drawn side by side,
wait only for the last run. They return PNG bytes: every file is still written by the calling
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
from .figures import FIGURE_RUNS, RunKey

#: How the first drawing process forks the second (a name of this module's, so that a test can
#: make it fail; no fork, as on Windows, is an OSError there).
_fork = getattr(os, "fork", None)


def available() -> bool:
    """Whether figures may be drawn in a forked process here: Linux (fork is safe with the
    libraries loaded; macOS's is not), two cores or more, and no thread besides this one (a
    fork copies only the calling thread, and a lock another holds would stay held)."""
    return (sys.platform.startswith("linux") and (os.cpu_count() or 1) > 1
            and threading.active_count() == 1)


#: The figures of each drawing process: the first (which draws fig1 before forking the second)
#: and the second. fig2 waits for Fig. 2's own runs, fig4 and fig5 for the three controllers'.
GROUPS: tuple[tuple[str, ...], ...] = (("fig1", "fig3", "fig2"), ("fig4", "fig5"))


class _Outbox:
    """Items sent on ``conn`` by a thread of their own, in order, so that the sender never
    waits for the reader (to a reader that has died, nothing)."""

    _END = object()

    def __init__(self, conn: Any) -> None:
        self._conn = conn
        self._items: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._write, name="boundtrack-figure-runs-out",
                                        daemon=True)
        self._thread.start()

    def put(self, item: Any) -> None:
        self._items.put(item)

    def _write(self) -> None:
        while (item := self._items.get()) is not self._END:
            with contextlib.suppress(OSError):
                self._conn.send(item)

    def finish(self, timeout: float | None = None) -> None:
        """Send what is queued, then stop."""
        self._items.put(self._END)
        self._thread.join(timeout)


class FigureProcess:
    """Processes drawing fig1 ... fig5 (:data:`GROUPS`) from the runs :meth:`send` gives."""

    def __init__(self) -> None:
        ctx = multiprocessing.get_context("fork")
        pipes = [ctx.Pipe() for _ in GROUPS]
        self._conns = [mine for mine, _ in pipes]
        theirs = [child for _, child in pipes]
        self._needs = [{k for name in group for k in FIGURE_RUNS[name]} for group in GROUPS]
        self._process = ctx.Process(target=_serve, args=(theirs, self._conns), daemon=True,
                                    name="boundtrack-figures")
        self._process.start()  # before this process starts a thread of its own
        for child in theirs:
            child.close()
        self._outboxes = [_Outbox(conn) for conn in self._conns]
        self._result: tuple[str, Any] | None = None

    def send(self, key: RunKey, run: Run) -> None:
        """One run of the study, as it ends, to the processes whose figures show it (it does
        not wait for them; to a process that has died, nothing: :meth:`pngs` says so)."""
        for outbox, needs in zip(self._outboxes, self._needs):
            if key in needs:
                outbox.put((key, run))

    def pngs(self) -> dict[str, bytes]:
        """{"fig1": PNG, ...}, once every run is sent (waits for the drawing to end); the
        drawing's error, if it failed (an OSError as a RuntimeError: it is not the disk's)."""
        if self._result is None:
            for outbox in self._outboxes:
                outbox.put(None)  # no more runs
                outbox.finish()
            self._result = self._collect()
            self._wait()
        status, value = self._result
        if status == "error":
            if isinstance(value, OSError):
                raise RuntimeError(f"drawing the figures failed: {value}") from value
            raise value
        return value

    def _collect(self) -> tuple[str, Any]:
        """("ok", the PNGs of every group) or ("error", the first error)."""
        out: dict[str, bytes] = {}
        for conn in self._conns:
            try:
                status, value = conn.recv()
            except (EOFError, OSError):
                return ("error", RuntimeError(
                    f"the process drawing the figures ended without them (exit status "
                    f"{self._wait()})"))
            if status == "error":
                return status, value
            out.update(value)
        return "ok", {name: out[name] for name in FIGURE_RUNS}

    def close(self) -> None:
        """End the drawing if it still runs (the study failed or was interrupted): the first
        process is ended, the second ends when its pipe closes."""
        if self._process.is_alive():
            self._process.terminate()
        self._wait()
        for outbox in self._outboxes:
            outbox.finish(timeout=5.0)  # to a closed pipe: at once
        for conn in self._conns:
            conn.close()

    def _wait(self) -> int | None:
        self._process.join(timeout=5.0)
        return self._process.exitcode


def start() -> FigureProcess | None:
    """A :class:`FigureProcess`, or None where :func:`available` says no."""
    return FigureProcess() if available() else None


class _Inbox:
    """The runs from the caller: (key, run) pairs until its end of runs (None)."""

    def __init__(self, conn: Any) -> None:
        self._conn = conn

    def runs(self) -> Iterator[Any]:
        """(key, run) pairs until the caller's end of runs."""
        while (item := self._conn.recv()) is not None:
            yield item

    def end(self) -> None:
        """The caller's end of runs, after the last run the figures needed (none may follow)."""
        if self._conn.recv() is not None:
            raise RuntimeError("more runs than the figures show")


def _draw(conn: Any, names: tuple[str, ...], done: dict[str, bytes] | None = None) -> None:
    """Draw ``names`` from the runs that come on ``conn`` (those in ``done`` are drawn
    already) and send the PNGs, or the error, back on it."""
    from .figures import render_figures

    try:
        inbox = _Inbox(conn)
        pngs = dict(done or {})
        pngs.update(render_figures(inbox.runs(), [n for n in names if n not in pngs]))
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


def _first_figure() -> dict[str, bytes]:
    """fig1, which shows no run: matplotlib, its fonts and its mathtext parser loaded on the
    way, before the second process is forked (it inherits them); {} if it fails (the error is
    then the first group's own, when it draws fig1 again)."""
    from .figures import draw, png_bytes

    try:
        return {"fig1": png_bytes(draw("fig1", {}))}
    except Exception:  # noqa: BLE001 (raised again, where it is reported)
        return {}


def _serve(conns: list[Any], parent_ends: list[Any]) -> None:
    """The first forked process: fig1, then the second process, then its own group."""
    for end in parent_ends:
        end.close()  # so that these ends see EOF when the caller goes away
    first, second = conns
    done = _first_figure()
    try:
        if _fork is None:
            raise OSError("no fork on this platform")
        pid: int | None = _fork()
    except OSError:  # no second process: both groups drawn here, one after the other
        pid = None
    if pid == 0:  # the second process: its group, then out without the first's cleanup
        try:
            first.close()
            _draw(second, GROUPS[1])
        finally:
            os._exit(0)
    if pid is not None:
        second.close()
    _draw(first, GROUPS[0], done)
    if pid is None:
        _draw(second, GROUPS[1])
    else:
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)
