<?xml version="1.0"?>
<!--
  staxbt's kinematic model of the Fetch arm with the bluction tool (no meshes).

  Joint origins, axes, position limits and velocity limits are the published Fetch numbers
  (see README.md in this folder); the collision primitives and the masses are staxbt's own
  rough sizing. Capsules are written as a cylinder plus two spheres. The three roll joints,
  continuous on the robot, are bounded to [-pi, pi] here. Velocity limits are the robot's
  hardware limits; the planning limits (lower for some joints) are in joint_limits.toml.

  Frames: base_link on the ground at the base centre, x forward, z up. tcp is the centre of
  the suction cup's face, axes parallel to gripper_link's (x along the tool, z up when level).
-->
<robot name="fetch_bluction">

  <link name="base_link">
    <inertial><origin xyz="0 0 0.15"/><mass value="70.0"/>
      <inertia ixx="1.2" ixy="0" ixz="0" iyy="1.2" iyz="0" izz="1.0"/></inertial>
    <collision name="base"><origin xyz="0 0 0.19"/>
      <geometry><cylinder radius="0.28" length="0.38"/></geometry></collision>
  </link>

  <joint name="torso_lift_joint" type="prismatic">
    <origin xyz="-0.086875 0 0.37743" rpy="0 0 0"/>
    <parent link="base_link"/><child link="torso_lift_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.38615" velocity="0.1" effort="450"/>
  </joint>

  <link name="torso_lift_link">
    <inertial><origin xyz="0 0 0.2"/><mass value="10.0"/>
      <inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.1"/></inertial>
    <!-- the column: it slides into the base, so it reaches below its own frame -->
    <collision name="column"><origin xyz="-0.02 0 0.06"/>
      <geometry><box size="0.26 0.30 0.56"/></geometry></collision>
    <!-- the head (pan and tilt are not modelled: the head is fixed, looking ahead) -->
    <collision name="head"><origin xyz="0.11 0 0.66"/>
      <geometry><box size="0.24 0.30 0.18"/></geometry></collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <origin xyz="0.119525 0 0.34858" rpy="0 0 0"/>
    <parent link="torso_lift_link"/><child link="shoulder_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6056" upper="1.6056" velocity="1.256" effort="33.82"/>
  </joint>

  <link name="shoulder_pan_link">
    <inertial><origin xyz="0.07 0 0.03"/><mass value="2.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision name="capsule"><origin xyz="0 0 0.02"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry></collision>
    <collision name="capsule_a"><origin xyz="0 0 0.06"/>
      <geometry><sphere radius="0.06"/></geometry></collision>
    <collision name="capsule_b"><origin xyz="0 0 -0.02"/>
      <geometry><sphere radius="0.06"/></geometry></collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <origin xyz="0.117 0 0.06" rpy="0 0 0"/>
    <parent link="shoulder_pan_link"/><child link="shoulder_lift_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.221" upper="1.518" velocity="1.454" effort="131.76"/>
  </joint>

  <link name="shoulder_lift_link">
    <inertial><origin xyz="0.12 0 0"/><mass value="2.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision name="capsule"><origin xyz="0.1095 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.06" length="0.219"/></geometry></collision>
    <collision name="capsule_a"><origin xyz="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry></collision>
    <collision name="capsule_b"><origin xyz="0.219 0 0"/>
      <geometry><sphere radius="0.06"/></geometry></collision>
  </link>

  <joint name="upperarm_roll_joint" type="revolute">
    <origin xyz="0.219 0 0" rpy="0 0 0"/>
    <parent link="shoulder_lift_link"/><child link="upperarm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.1416" upper="3.1416" velocity="1.571" effort="76.94"/>
  </joint>

  <link name="upperarm_roll_link">
    <inertial><origin xyz="0.1 0 0"/><mass value="2.3"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
    <collision name="capsule"><origin xyz="0.0665 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.055" length="0.133"/></geometry></collision>
    <collision name="capsule_a"><origin xyz="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry></collision>
    <collision name="capsule_b"><origin xyz="0.133 0 0"/>
      <geometry><sphere radius="0.055"/></geometry></collision>
  </link>

  <joint name="elbow_flex_joint" type="revolute">
    <origin xyz="0.133 0 0" rpy="0 0 0"/>
    <parent link="upperarm_roll_link"/><child link="elbow_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.251" upper="2.251" velocity="1.521" effort="66.18"/>
  </joint>

  <link name="elbow_flex_link">
    <inertial><origin xyz="0.1 0 0"/><mass value="2.1"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
    <collision name="capsule"><origin xyz="0.0985 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.055" length="0.197"/></geometry></collision>
    <collision name="capsule_a"><origin xyz="0 0 0"/>
      <geometry><sphere radius="0.055"/></geometry></collision>
    <collision name="capsule_b"><origin xyz="0.197 0 0"/>
      <geometry><sphere radius="0.055"/></geometry></collision>
  </link>

  <joint name="forearm_roll_joint" type="revolute">
    <origin xyz="0.197 0 0" rpy="0 0 0"/>
    <parent link="elbow_flex_link"/><child link="forearm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.1416" upper="3.1416" velocity="1.571" effort="29.35"/>
  </joint>

  <link name="forearm_roll_link">
    <inertial><origin xyz="0.08 0 0"/><mass value="1.6"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial>
    <collision name="capsule"><origin xyz="0.06225 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.05" length="0.1245"/></geometry></collision>
    <collision name="capsule_a"><origin xyz="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry></collision>
    <collision name="capsule_b"><origin xyz="0.1245 0 0"/>
      <geometry><sphere radius="0.05"/></geometry></collision>
  </link>

  <joint name="wrist_flex_joint" type="revolute">
    <origin xyz="0.1245 0 0" rpy="0 0 0"/>
    <parent link="forearm_roll_link"/><child link="wrist_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.16" upper="2.16" velocity="2.268" effort="25.7"/>
  </joint>

  <link name="wrist_flex_link">
    <inertial><origin xyz="0.07 0 0"/><mass value="1.6"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/></inertial>
    <collision name="capsule"><origin xyz="0.06925 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.05" length="0.1385"/></geometry></collision>
    <collision name="capsule_a"><origin xyz="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry></collision>
    <collision name="capsule_b"><origin xyz="0.1385 0 0"/>
      <geometry><sphere radius="0.05"/></geometry></collision>
  </link>

  <joint name="wrist_roll_joint" type="revolute">
    <origin xyz="0.1385 0 0" rpy="0 0 0"/>
    <parent link="wrist_flex_link"/><child link="wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.1416" upper="3.1416" velocity="2.268" effort="7.36"/>
  </joint>

  <link name="wrist_roll_link">
    <inertial><origin xyz="0.03 0 0"/><mass value="0.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <collision name="capsule"><origin xyz="0.03 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.045" length="0.06"/></geometry></collision>
    <collision name="capsule_a"><origin xyz="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry></collision>
    <collision name="capsule_b"><origin xyz="0.06 0 0"/>
      <geometry><sphere radius="0.045"/></geometry></collision>
  </link>

  <joint name="gripper_axis" type="fixed">
    <origin xyz="0.16645 0 0" rpy="0 0 0"/>
    <parent link="wrist_roll_link"/><child link="gripper_link"/>
  </joint>

  <!-- palm and closed fingers, holding the tool's handle -->
  <link name="gripper_link">
    <inertial><origin xyz="-0.06 0 0"/><mass value="1.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
    <collision name="palm"><origin xyz="-0.065 0 0"/>
      <geometry><box size="0.13 0.14 0.075"/></geometry></collision>
  </link>

  <joint name="tool_mount" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="gripper_link"/><child link="bluction_link"/>
  </joint>

  <!--
    The bluction tool, in gripper_link's frame: a 2 cm square shaft from inside the fingers
    (x = -0.03) to the tip (x = 0.24); a suction cup (radius 1 cm, 2 cm tall) under the tip, its
    face 4.5 cm below the axis, low enough that the palm and wrist clear the shelf floor while
    the tool pushes near it; two thin blades (3 mm) flanking the shaft and the cup over the
    last 14 cm, their outer faces at y = +/-0.0125 (the tool's widest point), their lower
    edges 3 mm above the cup's face so that only the cup touches a top face.
  -->
  <link name="bluction_link">
    <inertial><origin xyz="0.12 0 0"/><mass value="0.3"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
    <collision name="shaft"><origin xyz="0.105 0 0"/>
      <geometry><box size="0.27 0.02 0.02"/></geometry></collision>
    <collision name="cup"><origin xyz="0.228 0 -0.035"/>
      <geometry><cylinder radius="0.01" length="0.02"/></geometry></collision>
    <collision name="blade_left"><origin xyz="0.17 0.011 -0.016"/>
      <geometry><box size="0.14 0.003 0.052"/></geometry></collision>
    <collision name="blade_right"><origin xyz="0.17 -0.011 -0.016"/>
      <geometry><box size="0.14 0.003 0.052"/></geometry></collision>
  </link>

  <joint name="tcp_joint" type="fixed">
    <origin xyz="0.228 0 -0.045" rpy="0 0 0"/>
    <parent link="bluction_link"/><child link="tcp"/>
  </joint>

  <link name="tcp">
    <inertial><origin xyz="0 0 0"/><mass value="0.001"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
</robot>
