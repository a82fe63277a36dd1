"""The ``boundtrack`` command: parse (:mod:`boundtrack.cli.args`), run one command module.

Exit statuses: 0 success; 1 a certificate or check did not hold; 2 bad input (file, key, gain,
name); 3 a simulation or other run-time failure; 130 interrupted (Ctrl-C); 141 the reader of
the output went away (``boundtrack robots | head``), silently. Errors print one line per problem
and no traceback unless ``--debug`` is given (the traceback, then the same lines and status).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import traceback
from collections.abc import Iterator, Sequence

from ..errors import BoundtrackError
from .args import PARSERS
from .args import build_parser as build_parser_of

#: Subcommand name -> the module of boundtrack.cli whose ``run(args)`` carries it out (its
#: arguments are in :mod:`boundtrack.cli.args`). A name not in ``args.PARSERS`` is a command
#: added from outside: its module also defines ``register(subparsers)``.
COMMANDS = {name: name for name in PARSERS}

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_RUNTIME, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: 128 + SIGPIPE, what a shell reports for a command whose reader closed the pipe.
EXIT_PIPE_CLOSED = 141


def command_module(name: str):  # noqa: ANN201
    """The module that runs command ``name`` (imported only when that command runs)."""
    return importlib.import_module(f".{COMMANDS[name]}", __package__)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command (arguments only: no command module is imported for it,
    except the ``register`` of commands added from outside)."""
    extra = {name: command_module(name).register for name in COMMANDS if name not in PARSERS}
    return build_parser_of(extra)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``boundtrack`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    if args.quiet and hasattr(args, "no_progress"):
        args.no_progress = True
    try:
        run = getattr(args, "func", None) or command_module(args.command).run
        with _quiet(args.quiet):
            status = run(args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's last flush
    except BrokenPipeError:
        # the reader stopped reading (head, less): nothing to tell it; later writes, and the
        # interpreter's last flush, go nowhere instead of failing again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_PIPE_CLOSED
    except BaseException as exc:  # noqa: BLE001 (every failure ends here, as a status)
        if isinstance(exc, SystemExit):
            raise
        if args.debug:  # the traceback, then the same lines and status as without --debug
            traceback.print_exc()
        lines, code = describe_failure(exc)
        for line in lines:
            print(f"boundtrack {args.command}: {line}", file=sys.stderr)
        return code
    return int(status or 0)


@contextlib.contextmanager
def _quiet(on: bool) -> Iterator[None]:
    """With ``on``, what the command prints on stdout goes nowhere (warnings and errors are on
    stderr and stay)."""
    if not on:
        yield
        return
    with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
        yield


def describe_failure(exc: BaseException) -> tuple[list[str], int]:
    """The one place a failure becomes lines for the user and an exit status.

    boundtrack's own errors carry their status (2 bad input, 3 run-time, 1 a check that did
    not hold); Ctrl-C is 130; anything else is a run-time failure (3) described in one line,
    with ``--debug`` for the traceback. Status 1 is never given to an unexpected failure, so a
    script reading 1 as "certificate not held" is not misled.
    """
    if isinstance(exc, BoundtrackError):
        lines = [f"error: {line}" for line in str(exc).splitlines()] or [type(exc).__name__]
        return lines, int(getattr(exc, "exit_status", EXIT_RUNTIME))
    if isinstance(exc, KeyboardInterrupt):
        return ["interrupted"], EXIT_INTERRUPTED
    if isinstance(exc, MemoryError):
        return ["error: out of memory (a run, a sweep or a file larger than this machine "
                "holds); shorten the duration, lower the rate or split the work"], EXIT_RUNTIME
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return [f"error: {where}{exc.strerror or exc}"], EXIT_RUNTIME
    if isinstance(exc, RecursionError):
        return ["error: an input nested too deeply to read"], EXIT_BAD_INPUT
    first = (str(exc).splitlines() or [""])[0]
    return [f"error: unexpected {type(exc).__name__}: {first} (rerun with --debug for the "
            "traceback, and report it)"], EXIT_RUNTIME


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
