<?xml version="1.0"?>
<!--
  The planar RPR arm of Luo, Ahmad & Zribi (1992), section 6.1, Fig. 2, Table 1.

  Chain (URDF / rac joint order):  phi1 (revolute about z at the base)
                                   -> r1   (prismatic along the rotated x axis, 0 <= r1 <= l1 = 1.0 m)
                                   -> phi2 (revolute about z at the tip of the prismatic link)
                                   -> link 2 of length r2 = 0.6 m with the 5 kg load at its tip.
  The paper writes q = (r1, phi1, phi2); rac keeps this URDF order (phi1, r1, phi2) and
  converts only where it compares with the paper (rac.rpr.to_paper / from_paper), ERRATA item 1.

  Inertial values (ERRATA item 3), Table 1: m1 = 0.5 kg, m2 = 0.3 kg, mL = 5.0 kg, l1 = 1.0 m, r2 = 0.6 m.
  * rotor (the link turned by phi1): carries no inertia (mass 0).
  * link1: the radial link is a uniform rod of mass m1 and length l1 whose TIP is at the
    prismatic joint position r1.  Its frame is at the tip, so the centre of mass is at
    x = -l1/2 = -0.5 m, and about the centre  Izz = Iyy = m1 l1^2 / 12 = 0.0416667 kg m^2
    (a thin rod along x: Ixx = 0).
  * link2: uniform rod of mass m2 and length r2, centre at x = r2/2 = 0.3 m,
    Izz = Iyy = m2 r2^2 / 12 = 0.009 kg m^2.
  * load: point mass mL = 5 kg at the tip of link 2 (x = r2 = 0.6 m), zero rotational inertia.
  With these, the planar dynamics are exactly the paper's D(q; theta) (with cos/sin of phi2,
  ERRATA item 2) for
    theta1 = m1 + m2 + mL         = 5.8
    theta2 = (m2/2 + mL) r2       = 3.09
    theta3 = (m2/3 + mL) r2^2     = 1.836
    theta4 = m1 l1                = 0.5
    theta5 = m1 l1^2 / 3          = 0.1667
  Gravity (-z) is normal to the plane of motion, so g(q) = 0.
  Angular joints have no limits in the paper; +-2 pi is set so that the URDF is valid.
-->
<robot name="rpr">
  <material name="grey"><color rgba="0.6 0.6 0.6 1.0"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1.0"/></material>
  <material name="orange"><color rgba="0.9 0.5 0.1 1.0"/></material>
  <material name="red"><color rgba="0.8 0.1 0.1 1.0"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="phi1" type="revolute">
    <parent link="base_link"/>
    <child link="rotor"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="20"/>
  </joint>

  <!-- The rotating base link carries no inertia (ERRATA item 3). -->
  <link name="rotor">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.04"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="r1" type="prismatic">
    <parent link="rotor"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="1.0" effort="1000" velocity="5"/>
  </joint>

  <!-- Uniform rod, mass m1 = 0.5 kg, length l1 = 1.0 m, tip at the joint position r1. -->
  <link name="link1">
    <inertial>
      <origin xyz="-0.5 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.041666666666666664" iyz="0.0" izz="0.041666666666666664"/>
    </inertial>
    <visual>
      <origin xyz="-0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1.0 0.04 0.04"/></geometry>
      <material name="blue"/>
    </visual>
  </link>

  <joint name="phi2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="20"/>
  </joint>

  <!-- Uniform rod, mass m2 = 0.3 kg, length r2 = 0.6 m. -->
  <link name="link2">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.009" iyz="0.0" izz="0.009"/>
    </inertial>
    <visual>
      <origin xyz="0.3 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.6 0.03 0.03"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="load_joint" type="fixed">
    <parent link="link2"/>
    <child link="load"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Point mass mL = 5 kg at the tip of link 2. -->
  <link name="load">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.0" ixy="0.0" ixz="0.0" iyy="0.0" iyz="0.0" izz="0.0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="red"/>
    </visual>
  </link>

  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee"/>
    <origin xyz="0.6 0 0" rpy="0 0 0"/>
  </joint>

  <!-- End-effector frame at the tip of link 2. -->
  <link name="ee"/>
</robot>
