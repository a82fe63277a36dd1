"""The control law: saturations, the filter of Eqs. (11)-(13), Eq. (14) and its named
instances, the baselines registered beside them (by :mod:`~boundtrack.control.law` as it is
imported), desired trajectories. The package imports none of them: a saturation or a
trajectory is used without the dynamics (Pinocchio) the law needs."""
