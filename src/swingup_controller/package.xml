<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>swingup_controller</name>
  <version>0.1.0</version>
  <description>
    Swing-up regrasp controller: the energy law (eq. 18, with friction compensation),
    Algorithm 1 as a state machine, pitch selection and the planner's rollout, the state
    estimator, and the controller node.
  </description>
  <maintainer email="swingup@example.com">swingup</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>swingup_interfaces</depend>
  <depend>swingup_core</depend>
  <depend>swingup_sim</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>std_srvs</depend>
  <depend>python3-numpy</depend>
  <depend>python3-yaml</depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
