<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingup_core</name>
  <version>0.2.0</version>
  <description>The swing-up regrasp's shared pure model (the bar, eqs. 3, 6, 9-12; the semi-active joint, eqs. 4-8; the UR5 arm) and the node plumbing every swingup node uses (parameters, life cycle).</description>
  <maintainer email="swingup@example.com">swingup</maintainer>
  <license>Apache-2.0</license>
  <depend>rclpy</depend>
  <depend>mcap_recorder</depend>
  <depend>python3-numpy</depend>
  <depend>python3-yaml</depend>
  <depend>pinocchio</depend>
  <depend>example-robot-data</depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
