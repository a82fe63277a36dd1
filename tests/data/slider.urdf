<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="carriage">
    <inertial><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="rail" type="prismatic">
    <parent link="base"/><child link="carriage"/><axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="0.3" effort="80" velocity="1"/>
  </joint>
</robot>
