"""Experiment files: the TOML schema shared by experiment and sweep files, and the default
experiment of an arm."""
