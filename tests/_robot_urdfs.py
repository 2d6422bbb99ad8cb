"""URDFs written by the robot tests (shared by ``test_robots.py`` and
``test_robots_phase2.py``)."""

# A two-link arm in a vertical plane (both axes along y, gravity along -z), with every
# centre-of-mass offset and product of inertia non-zero so no base parameter is ~0 and
# relative errors mean something.
ARM2_URDF = """<?xml version="1.0"?>
<robot name="arm2">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0.15 0.02 0.01" rpy="0 0 0"/><mass value="1.2"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="-0.0001" iyy="0.012" iyz="0.0003" izz="0.011"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.12 -0.015 0.02" rpy="0 0 0"/><mass value="0.8"/>
      <inertia ixx="0.002" ixy="-0.0001" ixz="0.0002" iyy="0.006" iyz="0.0001" izz="0.0055"/>
    </inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="3.0" effort="20.0"/>
    <dynamics damping="0.1" friction="0.3"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="4.0" effort="10.0"/>
    <dynamics damping="0.05" friction="0.2"/>
  </joint>
</robot>
"""
