<?xml version="1.0"?>
<!-- A 2-link arm in the vertical x-z plane (joints about y, gravity along -z) with a 2-finger
     gripper: finger2 mimics finger1 (finger2 = 1.5 finger1 + 0.01 m). finger1 slides along the
     hand's z axis, finger2 along its x axis, so where finger2 is held changes the gravity torque.
     Numbers for the hand computation in tests/test_real_arms.py. -->
<robot name="mimic_gripper_arm">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0.5 0 0"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/></inertial>
  </link>
  <link name="fore">
    <inertial><origin xyz="0.25 0 0"/><mass value="1.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial>
  </link>
  <link name="finger1_link">
    <inertial><mass value="0.1"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <link name="finger2_link">
    <inertial><mass value="0.1"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="60" velocity="3"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="20" velocity="3"/>
  </joint>
  <joint name="finger1" type="prismatic">
    <parent link="fore"/><child link="finger1_link"/><origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
  </joint>
  <joint name="finger2" type="prismatic">
    <parent link="fore"/><child link="finger2_link"/><origin xyz="0.5 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.08" effort="10" velocity="0.1"/>
    <mimic joint="finger1" multiplier="1.5" offset="0.01"/>
  </joint>
</robot>
