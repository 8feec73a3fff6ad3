<?xml version="1.0"?>
<!-- paper_hw: the planar two-link SEA robot of Petit, Lakatos, Friedl, Albu-Schaeffer (SYROCO 2012), Table 1.
     Both joint axes are along z, parallel to gravity (-z), so the arm moves in a horizontal plane and g(q) = 0.
     Link-1 length = 2 * CoM_1 = 0.084 m (an assumption; the paper does not give it). Link-2 length only
     affects the drawing. SEA parameters (springs, motors, gains) are in the .toml file beside this one. -->
<robot name="paper_hw">
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.012" rpy="0 0 0"/>
      <geometry><cylinder radius="0.013499999999999998" length="0.012"/></geometry>
      <material name="base"><color rgba="0.15 0.15 0.15 1.0"/></material>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="100"/>
  </joint>
  <link name="link1">
    <inertial>
      <!-- CoM 0.042 m from joint 1; J about the joint axis = 0.00021 kg m^2,
           so I_zz about the CoM = J - m*CoM^2 = 9.3576e-05 kg m^2 (parallel axis counted once, by the URDF parser) -->
      <origin xyz="0.042 0 0" rpy="0 0 0"/>
      <mass value="0.066"/>
      <inertia ixx="2.3394e-05" ixy="0" ixz="0" iyy="9.3576e-05" iyz="0" izz="9.3576e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.042 0 0" rpy="0 0 0"/>
      <geometry><box size="0.084 0.012 0.012"/></geometry>
      <material name="link1_grey"><color rgba="0.30 0.45 0.70 1.0"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.019200000000000002"/></geometry>
      <material name="hub1"><color rgba="0.20 0.20 0.20 1.0"/></material>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.084 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="100"/>
  </joint>
  <link name="link2">
    <inertial>
      <!-- CoM 0.012 m from joint 2; J about the joint axis = 9e-05 kg m^2,
           so I_zz about the CoM = J - m*CoM^2 = 7.3008e-05 kg m^2 (parallel axis counted once, by the URDF parser) -->
      <origin xyz="0.012 0 0" rpy="0 0 0"/>
      <mass value="0.118"/>
      <inertia ixx="1.8252e-05" ixy="0" ixz="0" iyy="7.3008e-05" iyz="0" izz="7.3008e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.042 0 0" rpy="0 0 0"/>
      <geometry><box size="0.084 0.012 0.012"/></geometry>
      <material name="link2_grey"><color rgba="0.30 0.45 0.70 1.0"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.019200000000000002"/></geometry>
      <material name="hub2"><color rgba="0.20 0.20 0.20 1.0"/></material>
    </visual>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.084 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
