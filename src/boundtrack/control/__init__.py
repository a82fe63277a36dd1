"""The control law: saturations, the filter of Eqs. (11)-(13), Eq. (14) and its named
instances, the baselines registered beside them, desired trajectories."""

from . import baselines as baselines  # registers computed_torque, saturated_pd_gravity
