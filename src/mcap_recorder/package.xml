<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mcap_recorder</name>
  <version>0.2.0</version>
  <description>A generic rosbag2-compatible MCAP recorder node (typed start/stop services, status topic), writer and bag tools (info, export, recover). Knows nothing of the robot.</description>
  <maintainer email="swingup@example.com">swingup</maintainer>
  <license>Apache-2.0</license>
  <depend>rclpy</depend>
  <depend>mcap_recorder_interfaces</depend>
  <depend>python3-yaml</depend>
  <depend>mcap</depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
