"""The control law: saturations, the filter of Eqs. (11)-(13), Eq. (14) and its named
instances, desired trajectories."""
