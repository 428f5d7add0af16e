<?xml version="1.0"?>
<!-- Five revolute joints far from their bounds, for the mixer's node tests: their
     position bounds and velocity limits are what the mixer reads of a robot_urdf -->
<robot name="test_chain">
  <link name="base"/>
  <link name="l0"/>
  <link name="l1"/>
  <link name="l2"/>
  <link name="l3"/>
  <link name="l4"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l0"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-10" upper="10" velocity="5" effort="10"/></joint>
  <joint name="j2" type="revolute"><parent link="l0"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-10" upper="10" velocity="5" effort="10"/></joint>
  <joint name="r1" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-10" upper="10" velocity="5" effort="10"/></joint>
  <joint name="r2" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-10" upper="10" velocity="5" effort="10"/></joint>
  <joint name="r3" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-10" upper="10" velocity="5" effort="10"/></joint>
</robot>
