<?xml version="1.0"?>
<!--
  direct_drive_2dof.urdf - the 2-DOF direct-drive arm of Liu & Zhu (2009), section
  "Simulation example and comparisons".

  The arm swings in the vertical x-z plane; both joints turn about +y and q = 0 hangs straight
  down, so the potential energy is -g (m1 lc1 + m2 l1) cos q1 - g m2 lc2 cos(q1 + q2) and
  G(q) has the printed sin-form. For a planar two-link arm (l = length, lc = joint-to-centre-of-
  mass distance, I = inertia about the centre of mass and the joint axis):

    M11 = m1 lc1^2 + I1 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2) + I2
    M12 = m2 (lc2^2 + l1 lc2 cos q2) + I2,        M22 = m2 lc2^2 + I2
    G1  = g (m1 lc1 + m2 l1) sin q1 + g m2 lc2 sin(q1 + q2),   G2 = g m2 lc2 sin(q1 + q2)

  Matching the printed matrices with Pinocchio's gravity g = 9.81 m/s^2 gives five equations:

    g m2 lc2             = 1.96    ->  m2 lc2 = 1.96 / 9.81            = 0.199796126401631 kg.m
    m2 l1 lc2            = 0.12    ->  l1 = 0.12 / (m2 lc2)            = 0.6006122448979592 m
    m2 lc2^2 + I2        = 0.11
    g (m1 lc1 + m2 l1)   = 48.02   ->  m1 lc1 = 48.02 / 9.81 - m2 l1
    m1 lc1^2 + I1 + m2 l1^2 = 3.3 - 0.11 = 3.19

  Two masses are free; we choose m1 = 10 kg and m2 = 2 kg, which gives

    link 1: m1 = 10 kg,  lc1 = 0.3693780607044041 m,  I1 = 1.1041283452598034 kg.m^2
    link 2: m2 = 2 kg,   lc2 = 0.09989806320081548 m, I2 = 0.09004075393745176 kg.m^2

  (I about the centre of mass and the y axis). The inertias about the other axes (x equal to the
  y one, z = 0.01 kg.m^2, a slender link along z) do not enter the planar dynamics and satisfy
  the triangle inequality. The C matrix then follows from M by the Christoffel symbols and equals
  the printed one. Viscous friction F_v = diag{2.5, 0.2} N.m.s/rad is the joints'
  <dynamics damping>; the torque limits 120 and 20 N.m are their <limit effort>. The paper gives
  no position or velocity limits; the ones below (+-2 pi rad, 10 rad/s) admit its trajectory.
  Link 2's length l2 = 0.4 m (visual only; it does not enter the dynamics).
-->
<robot name="direct_drive_2dof">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1.0"/></material>
  <material name="link_blue"><color rgba="0.20 0.45 0.80 1.0"/></material>
  <material name="link_orange"><color rgba="0.90 0.55 0.15 1.0"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.2 0.2 0.1"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="120" velocity="10"/>
    <dynamics damping="2.5" friction="0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.3693780607044041" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="1.1041283452598034" ixy="0" ixz="0" iyy="1.1041283452598034" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.3003061224489796" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.6006122448979592"/></geometry>
      <material name="link_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.08"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 -0.6006122448979592" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="20" velocity="10"/>
    <dynamics damping="0.2" friction="0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 -0.09989806320081548" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.09004075393745176" ixy="0" ixz="0" iyy="0.09004075393745176" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.4"/></geometry>
      <material name="link_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
