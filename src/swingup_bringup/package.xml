<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingup_bringup</name>
  <version>0.2.0</version>
  <description>Launch file for the whole swing-up regrasp graph.</description>
  <maintainer email="swingup@example.com">swingup</maintainer>
  <license>Apache-2.0</license>
  <depend>swingup_core</depend>
  <depend>swingup_sim</depend>
  <depend>swingup_controller</depend>
  <depend>swingup_supervisor</depend>
  <depend>mcap_recorder</depend>
  <depend>launch_ros</depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
