<?xml version="1.0"?>
<!--
  The planar 2-link arm of Zhang et al. (IEEE Access 2020), eqs. (34)-(37), with the paper's
  TRUE parameters: point masses m1 = 0.5 kg and m2 = 1.5 kg at the link ends, link lengths
  r1 = r2 = 1 m. The arm moves in the vertical x-z plane; joint angles are measured from the
  horizontal (+x), positive upwards (axis -y), so gravity (-z, g = 9.8 m/s^2, set by the loader)
  gives g(q) of eq. (36). The rotor inertias J1 = J2 = 5 kg.m^2 are joint armature: URDF has no
  tag for it, so it lives in paper_2dof.srdf (rotor_params) and the loader applies it.
  Point masses carry a tiny isotropic inertia (1e-12 kg.m^2) so that the inertia is valid.
-->
<robot name="paper_2dof">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="orange"><color rgba="0.95 0.55 0.1 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.08" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="1000" velocity="20"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1.0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="1.0"/></geometry>
      <material name="blue"/>
    </visual>
    <visual>
      <origin xyz="1.0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.08"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="1000" velocity="20"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="1.0 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="1.0"/></geometry>
      <material name="blue"/>
    </visual>
    <visual>
      <origin xyz="1.0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
</robot>
