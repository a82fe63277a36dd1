"""The ``boundtrack`` command: parse arguments, call one library function, print."""
