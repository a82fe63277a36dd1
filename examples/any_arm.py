"""Track a minimum-jerk motion on the Panda with the library API, certified before it runs.

    python examples/any_arm.py            # prints the certificate, the metrics, saves a run
"""

from pathlib import Path

import numpy as np

import boundtrack as bt
from boundtrack.analysis import metrics
from boundtrack.analysis.certificate import certify
from boundtrack.control.trajectories import MinimumJerk, check_limits
from boundtrack.sim.sampled import SampledController, simulate_sampled

robot = bt.load_robot("panda")  # example-robot-data's Panda, fingers locked
home = robot.default_posture()  # the SRDF "default" posture [rad]
reach = home + np.array([0.4, 0.2, -0.3, 0.3, 0.0, -0.2, 0.5])  # [rad]
trajectory = MinimumJerk(times=[0.0, 3.0, 6.0], waypoints=[home, reach, home])  # [s], [rad]
check_limits(robot, trajectory, 8.0)  # raises, naming joint and time, if a limit is left

gains = bt.Gains.for_robot(
    robot,
    kp=[20, 2, 15, 15, 2.5, 2.5, 4],  # [N.m]
    kd=[6, 1.5, 6, 6, 0.5, 0.6, 0.3],  # [N.m]
    ke=1.0,
    kxi=1.0,
    u=100.0,  # [1/s]
)
controller = bt.make_controller("liu_zhu", robot, gains)

cert = certify(controller, trajectory, 8.0, margin=0.05)
print(cert.table())
print("certified:", cert.certified)

# a real robot's 1 kHz loop would do exactly this with measured joint angles
loop = SampledController(controller, trajectory, rate=1000.0)
loop.reset()
tau0 = loop.compute(0.0, home + 0.05)  # [N.m]
print("first torque [N.m]:", np.round(tau0, 3))

run = simulate_sampled(controller, trajectory, 8.0, rate=1000.0, q0=home + 0.05)
print(metrics.evaluate(run).table(run.joint_names))
print("peak |tau| / tau_M:", np.round(metrics.peak_torque(run) / robot.effort_limit, 3))
print("saved", run.save(Path("results/track/panda_minimum_jerk.npz")))
