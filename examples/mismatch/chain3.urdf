<?xml version="1.0"?>
<!-- What chain3 looks like in Meshcat (drawn only, never simulated): a
     rotor (its angle x1) and, beside it, the pendulum it drives through a
     spring (its angle z1), both on revolute joints about y. scenario.yaml's
     geometry.positions maps X = (z1, z2, x1, x2, x3) to (rotor, pendulum). -->
<robot name="chain3">
  <link name="base"/>
  <joint name="base_weld" type="fixed">
    <parent link="world"/>
    <child link="base"/>
  </joint>
  <link name="rotor">
    <inertial><mass value="1"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.15" length="0.05"/></geometry>
      <material name="blue"><color rgba="0.2 0.35 0.85 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 0.1"/>
      <geometry><box size="0.03 0.06 0.1"/></geometry>
      <material name="white"><color rgba="1 1 1 1"/></material>
    </visual>
  </link>
  <joint name="rotor_joint" type="revolute">
    <parent link="base"/>
    <child link="rotor"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="pendulum">
    <inertial><mass value="1"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual>
      <origin xyz="0 0 -0.3"/>
      <geometry><box size="0.04 0.04 0.6"/></geometry>
      <material name="orange"><color rgba="0.95 0.55 0.1 1"/></material>
    </visual>
  </link>
  <joint name="pendulum_joint" type="revolute">
    <origin xyz="0.6 0 0"/>
    <parent link="base"/>
    <child link="pendulum"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
