<?xml version="1.0"?>
<!-- A hub and a light damped rotor on one vertical axis (both joints about z through the same
     line, both bodies centred on it). Gravity (along -z) loads neither joint, and the mass
     matrix is constant: M = [[I1 + I2, I2], [I2, I2]] with I1 = 3e-5 and I2 = 1e-5 kg.m^2
     (the bodies' izz). The rotor's effective inertia is the Schur complement
     M22 - M12^2 / M11 = I1 I2 / (I1 + I2) = 7.5e-6 kg.m^2 (M22 = 1e-5), so its friction
     f_v = 0.31 N.m.s/rad is a pole f_v / m = 41333 1/s. -->
<robot name="light_rotor">
  <link name="base"/>
  <link name="hub_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/>
      <inertia ixx="2e-5" ixy="0" ixz="0" iyy="2e-5" iyz="0" izz="3e-5"/></inertial>
  </link>
  <link name="rotor_link">
    <inertial><origin xyz="0 0 0.02"/><mass value="0.05"/>
      <inertia ixx="6e-6" ixy="0" ixz="0" iyy="6e-6" iyz="0" izz="1e-5"/></inertial>
  </link>
  <joint name="hub" type="revolute">
    <parent link="base"/><child link="hub_link"/><origin xyz="0 0 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="10"/>
  </joint>
  <joint name="rotor" type="revolute">
    <parent link="hub_link"/><child link="rotor_link"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="10"/>
    <dynamics damping="0.31"/>
  </joint>
</robot>
