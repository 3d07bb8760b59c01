<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingup_studies</name>
  <version>0.2.0</version>
  <description>Headless studies of the swing-up regrasp: the success map (sweep), robustness curves, and the libraries of scripts/bench and scripts/soak.</description>
  <maintainer email="swingup@example.com">swingup</maintainer>
  <license>Apache-2.0</license>
  <depend>swingup_core</depend>
  <exec_depend>mcap_recorder</exec_depend>
  <depend>swingup_sim</depend>
  <depend>swingup_controller</depend>
  <exec_depend>swingup_interfaces</exec_depend>
  <exec_depend>swingup_supervisor</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <depend>python3-numpy</depend>
  <depend>python3-matplotlib</depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
