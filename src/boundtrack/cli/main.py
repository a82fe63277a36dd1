"""The ``boundtrack`` command: argparse subcommands, one module each in :mod:`boundtrack.commands`.

Exit statuses: 0 success; 1 a certificate or check did not hold; 2 bad input (file, key, gain,
name); 3 a simulation or other run-time failure; 130 interrupted (Ctrl-C). Errors print one line
per problem and no traceback unless ``--debug`` is given.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .._version import __version__
from ..errors import BoundtrackError

#: Subcommand name -> module in boundtrack.commands defining ``register(subparsers)``.
COMMANDS = {
    "reproduce": "reproduce",
    "track": "track",
    "certify": "certify",
    "robots": "robots",
    "view": "view",
    "sweep": "sweep",
}

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_RUNTIME, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="boundtrack",
        description="Bounded-input trajectory tracking for robot arms (Liu & Zhu 2009, Eq. (14)).",
    )
    parser.add_argument("--version", action="version", version=f"boundtrack {__version__}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS.values():
        try:
            mod = importlib.import_module(f".{module}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("boundtrack.cli"):
                continue  # command not part of this build
            raise
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``boundtrack`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        status = args.func(args)
    except BoundtrackError as exc:
        if args.debug:
            raise
        for line in str(exc).splitlines() or [type(exc).__name__]:
            print(f"boundtrack {args.command}: error: {line}", file=sys.stderr)
        return int(getattr(exc, "exit_status", EXIT_RUNTIME))
    except KeyboardInterrupt:
        if args.debug:
            raise
        print(f"boundtrack {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return int(status or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
