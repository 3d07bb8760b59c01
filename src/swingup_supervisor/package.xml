<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingup_supervisor</name>
  <version>0.2.0</version>
  <description>The regrasp supervisor: one regrasp at a time over /swingup/regrasp (service and action), its episode bags, and the regrasp client.</description>
  <maintainer email="swingup@example.com">swingup</maintainer>
  <license>Apache-2.0</license>
  <depend>rclpy</depend>
  <depend>swingup_interfaces</depend>
  <depend>swingup_core</depend>
  <depend>swingup_controller</depend>
  <depend>std_srvs</depend>
  <depend>mcap_recorder_interfaces</depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
