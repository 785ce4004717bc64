<?xml version="1.0"?>
<!-- One-DOF PFVA test arm of the seed's Chapter 6 (Table 6.3) and Chapter 7.
     joint1 turns about z. The output link is 0.5 m long (Example 6.4, footnote 41) and carries
     5 kg at a radius of gyration of 0.5 m (Table 6.3: 1.25 kg*m^2 about the joint): modelled
     as the mass at the tip, x = 0.5 m, with a small own inertia of 1e-4 kg*m^2.
     With gravity along -x (pfva_dyn.prototype.prototype_robot(gravity=True)) theta = 0 hangs
     straight down and theta is the angle to the vertical. Frame "tip" is the link end. -->
<robot name="pfva_1dof">
  <link name="base_link">
    <visual><geometry><cylinder radius="0.06" length="0.08"/></geometry></visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="output_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="500" velocity="5"/>
  </joint>
  <link name="output_link">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.5"/></geometry>
    </visual>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="output_link"/>
    <child link="tip"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
