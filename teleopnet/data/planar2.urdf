<?xml version="1.0"?>
<!--
  planar2: two-link planar arm for teleopnet.

  Both revolute joints turn about the +y axis, so the arm moves in the x-z plane and
  gravity (-9.81 m/s^2 along world z) lies in that plane. With q = 0 the arm points along +x.
  Orientation convention: a positive joint angle rotates +x towards -z (right-hand rule about +y),
  i.e. positive q moves the arm DOWN. Hence the gravity torque is
    g(q) = -9.81 * [ (m1 lc1 + m2 l1) cos q1 + m2 lc2 cos(q1+q2),  m2 lc2 cos(q1+q2) ].

  Link 1: length 0.40 m, mass 1.0 kg, COM at 0.20 m; link 2: length 0.30 m, mass 0.8 kg, COM at 0.15 m.
  Thin rods along their local x axis: inertia about the COM m l^2/12 about y and z, 1e-6 about x
  (so that the inertia tensor is physically valid).
  I1 = 1.0 * 0.40^2 / 12 = 0.0133333333333, I2 = 0.8 * 0.30^2 / 12 = 0.006.
  Joint limits: position +-pi, effort 20 N m, velocity 10 rad/s.
  End effector: fixed joint ee_joint / link "ee" at the tip of link 2 (0.30 m).
  Visual geometry (for `teleop view`; no effect on the dynamics): a pedestal, a cylinder at each
  joint (axis y), a box per link, a sphere at the end effector.
-->
<robot name="planar2">
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.12"/></geometry>
      <material name="pedestal"><color rgba="0.35 0.35 0.38 1"/></material>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="20" velocity="10"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.20 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.013333333333333334" iyz="0" izz="0.013333333333333334"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
      <material name="joint"><color rgba="0.2 0.2 0.22 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.20 0 0" rpy="0 0 0"/>
      <geometry><box size="0.40 0.04 0.04"/></geometry>
      <material name="link"><color rgba="0.25 0.5 0.85 1"/></material>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.40 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="20" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="joint"><color rgba="0.2 0.2 0.22 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <geometry><box size="0.30 0.035 0.035"/></geometry>
      <material name="link"><color rgba="0.25 0.5 0.85 1"/></material>
    </visual>
  </link>

  <joint name="ee_joint" type="fixed">
    <parent link="link2"/>
    <child link="ee"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
  </joint>

  <link name="ee">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="tool"><color rgba="0.9 0.9 0.92 1"/></material>
    </visual>
  </link>
</robot>
