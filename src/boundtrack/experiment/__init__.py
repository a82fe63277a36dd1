"""Experiments: the TOML schema shared by experiment and sweep files, the default experiment of
an arm, and the comparison of the bounded law with the baselines on one experiment."""
