"""The version of boundtrack, read by the package, the CLI, run metadata and the build."""

__version__ = "0.1.0"
