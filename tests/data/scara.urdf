<?xml version="1.0"?>
<!-- A SCARA-like arm: two revolute joints about the vertical z axis and a prismatic quill that
     slides along z (limits [0, 0.2] m). Gravity acts along -z, so it loads only the quill:
     G = (0, 0, m_quill g) = (0, 0, 1.5 x 9.81) N, whatever the posture. -->
<robot name="scara">
  <link name="base"/>
  <link name="arm1">
    <inertial><origin xyz="0.2 0 0"/><mass value="3.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"/></inertial>
  </link>
  <link name="arm2">
    <inertial><origin xyz="0.15 0 0"/><mass value="2.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.015" iyz="0" izz="0.015"/></inertial>
  </link>
  <link name="quill_link">
    <inertial><origin xyz="0 0 -0.1"/><mass value="1.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.0005"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm1"/><origin xyz="0 0 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="3"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="arm1"/><child link="arm2"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="20" velocity="3"/>
    <dynamics damping="0.05"/>
  </joint>
  <joint name="quill" type="prismatic">
    <parent link="arm2"/><child link="quill_link"/><origin xyz="0.3 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.2" effort="100" velocity="0.5"/>
    <dynamics damping="5"/>
  </joint>
</robot>
