<?xml version="1.0"?>
<!-- A 2-link arm in the vertical x-z plane (joints about y, gravity along -z) whose elbow only
     folds: its limits [2.6, 3.0] rad keep the forearm doubled back over the upper arm. Both links
     are 1 m long, 2 kg, centre of mass at mid-length. Gravity on the shoulder is g times the
     horizontal lever of the mass: over every configuration at most 9.81 (2 x 0.5 + 2 x 1.5) =
     39.24 N.m (the arm stretched out), inside the limits at most 9.81 sqrt(10 + 6 cos 2.6) =
     21.62 N.m (tests/test_real_arms.py). The shoulder's 30 N.m covers the second only. -->
<robot name="folded_arm">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0.5 0 0"/><mass value="2.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.17" iyz="0" izz="0.17"/></inertial>
  </link>
  <link name="fore">
    <inertial><origin xyz="0.5 0 0"/><mass value="2.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.17" iyz="0" izz="0.17"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="30" velocity="3"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="2.6" upper="3.0" effort="20" velocity="3"/>
    <dynamics damping="0.2"/>
  </joint>
</robot>
