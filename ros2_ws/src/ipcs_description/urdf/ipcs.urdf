<?xml version="1.0"?>
<!--
  The bi-axial inverted pendulum on its ball-screw X-Y table (ipcs). The joints are those of
  /ipcs/joint_states (names.JOINT_NAMES): cart_x, cart_y (prismatic, m) and pendulum_theta,
  pendulum_phi (revolute, rad), with the signs of the model (eq. (13); ipcs_model.dynamics):
  the rod points along u = (sin(theta) cos(phi), sin(phi), cos(theta) cos(phi)) in the table frame.

  pendulum_theta turns about +y (right-handed: theta > 0 leans the rod toward +x).
  pendulum_phi turns about the theta link's x axis, but LEFT-HANDED about +x: phi > 0 leans the rod
  toward +y, which a right-handed turn about +x would do for phi < 0. The URDF therefore gives
  pendulum_phi the axis -x (a right-handed turn about -x is a left-handed one about +x).

  Lengths are the paper's rig (ipcs_model's default parameters): table travel 0.32 m on each
  axis (+-0.16 m), head at 0.32 m from the pivot, rod 0.335 m. The frame "table" is the fixed
  frame of the states' header.frame_id.
-->
<robot name="ipcs">
  <material name="frame"><color rgba="0.55 0.55 0.6 1.0"/></material>
  <material name="carriage"><color rgba="0.2 0.4 0.8 1.0"/></material>
  <material name="rod"><color rgba="0.9 0.9 0.9 1.0"/></material>
  <material name="head"><color rgba="0.85 0.2 0.2 1.0"/></material>

  <link name="table">
    <visual>
      <origin xyz="0 0 -0.03"/>
      <geometry><box size="0.40 0.40 0.02"/></geometry>
      <material name="frame"/>
    </visual>
  </link>

  <link name="x_carriage">
    <visual>
      <origin xyz="0 0 -0.015"/>
      <geometry><box size="0.06 0.40 0.01"/></geometry>
      <material name="carriage"/>
    </visual>
  </link>
  <joint name="cart_x" type="prismatic">
    <parent link="table"/>
    <child link="x_carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.16" upper="0.16" effort="100" velocity="2.0"/>
  </joint>

  <link name="y_carriage">
    <visual>
      <origin xyz="0 0 -0.005"/>
      <geometry><box size="0.06 0.06 0.01"/></geometry>
      <material name="carriage"/>
    </visual>
  </link>
  <joint name="cart_y" type="prismatic">
    <parent link="x_carriage"/>
    <child link="y_carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.16" upper="0.16" effort="100" velocity="2.0"/>
  </joint>

  <link name="theta_link"/>
  <joint name="pendulum_theta" type="revolute">
    <parent link="y_carriage"/>
    <child link="theta_link"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.3141592653589793" upper="0.3141592653589793" effort="0" velocity="20.0"/>
  </joint>

  <link name="rod">
    <visual>
      <origin xyz="0 0 0.1675"/>
      <geometry><cylinder radius="0.004" length="0.335"/></geometry>
      <material name="rod"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.32"/>
      <geometry><sphere radius="0.015"/></geometry>
      <material name="head"/>
    </visual>
  </link>
  <!-- axis -x: phi is left-handed about +x (see the comment at the top) -->
  <joint name="pendulum_phi" type="revolute">
    <parent link="theta_link"/>
    <child link="rod"/>
    <origin xyz="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.3141592653589793" upper="0.3141592653589793" effort="0" velocity="20.0"/>
  </joint>
</robot>
