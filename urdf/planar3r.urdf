<?xml version="1.0"?>
<!--
  Planar 3R PFVA-driven arm of Appendix D (Rabindran 2009), in the dissertation's world frame:
  the arm moves in the x-y plane, all joints turn about z, gravity is (0, -g, 0) (pfva_dyn.arm3r
  sets it; Pinocchio's default would be -z).
  Link lengths L1 = L2 = 0.5 m, tool point 0.34 m along link 3 (frame "tool").
  Masses 10, 10, 5 kg; centres of mass at half link length; only I_zz is non-zero.
  Chosen where Table D.2 is illegible (see pfva_dyn/arm3r.py): I_zz = 0.25 kg m^2 for links 1
  and 2 (the exponent is unreadable; 0.25 is close to a slender 10 kg, 0.5 m rod, 0.208),
  link 3's centre of mass at 0.17 m (half the tool distance).
  The transmissions below are design case 3 of Table D.3 (rsf 255.4, 24.3, 1.0); the TOML specs
  in urdf/planar3r_case{1,2,3}.toml hold all three cases.
-->
<robot name="planar3r">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>

  <link name="base_link">
    <visual>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="150" velocity="2.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.25"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.06 0.04"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="100" velocity="2.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.25"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.05 0.04"/></geometry>
      <material name="blue"/>
    </visual>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="40" velocity="2.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.17 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0.17 0 0" rpy="0 0 0"/>
      <geometry><box size="0.34 0.04 0.04"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.34 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool">
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <!-- Design case 3 of Table D.3 (pfva_dyn <transmission> form; see pfva_dyn/spec.py) -->
  <transmission name="joint1_pfva">
    <type>pfva_dyn/PFVA</type>
    <joint name="joint1" role="output">
      <offset>0.0</offset>
    </joint>
    <actuator name="joint1_va" role="va">
      <mechanical_reduction>1.0</mechanical_reduction>
      <param name="inertia">9.2436e-06</param>
      <param name="efficiency">0.225</param>
      <param name="backdrive_efficiency">0.225</param>
      <param name="viscous">0.0</param>
      <param name="coulomb">0.0</param>
    </actuator>
    <actuator name="joint1_fa" role="fa">
      <mechanical_reduction>1.0</mechanical_reduction>
      <param name="inertia">0.0641</param>
      <param name="efficiency">0.997</param>
      <param name="backdrive_efficiency">0.997</param>
      <param name="viscous">0.0</param>
      <param name="coulomb">0.0</param>
    </actuator>
    <param name="rsf">255.4</param>
    <param name="gear_inertia">0.0146</param>
  </transmission>
  <transmission name="joint2_pfva">
    <type>pfva_dyn/PFVA</type>
    <joint name="joint2" role="output">
      <offset>0.0</offset>
    </joint>
    <actuator name="joint2_va" role="va">
      <mechanical_reduction>1.0</mechanical_reduction>
      <param name="inertia">4.6496e-05</param>
      <param name="efficiency">0.69</param>
      <param name="backdrive_efficiency">0.69</param>
      <param name="viscous">0.0</param>
      <param name="coulomb">0.0</param>
    </actuator>
    <actuator name="joint2_fa" role="fa">
      <mechanical_reduction>1.0</mechanical_reduction>
      <param name="inertia">0.0282</param>
      <param name="efficiency">0.988</param>
      <param name="backdrive_efficiency">0.988</param>
      <param name="viscous">0.0</param>
      <param name="coulomb">0.0</param>
    </actuator>
    <param name="rsf">24.3</param>
    <param name="gear_inertia">0.0146</param>
  </transmission>
  <transmission name="joint3_pfva">
    <type>pfva_dyn/PFVA</type>
    <joint name="joint3" role="output">
      <offset>0.0</offset>
    </joint>
    <actuator name="joint3_va" role="va">
      <mechanical_reduction>1.0</mechanical_reduction>
      <param name="inertia">0.0006</param>
      <param name="efficiency">0.995</param>
      <param name="backdrive_efficiency">0.995</param>
      <param name="viscous">0.0</param>
      <param name="coulomb">0.0</param>
    </actuator>
    <actuator name="joint3_fa" role="fa">
      <mechanical_reduction>1.0</mechanical_reduction>
      <param name="inertia">0.0006</param>
      <param name="efficiency">0.983</param>
      <param name="backdrive_efficiency">0.983</param>
      <param name="viscous">0.0</param>
      <param name="coulomb">0.0</param>
    </actuator>
    <param name="rsf">1.0</param>
    <param name="gear_inertia">0.0146</param>
  </transmission>
</robot>
