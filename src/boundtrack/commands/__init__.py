"""One module per ``boundtrack`` subcommand; each defines ``register(subparsers)``.

A command's ``register`` adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning the exit status. Heavy imports stay inside the callable.
"""
