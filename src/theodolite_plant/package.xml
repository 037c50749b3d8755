<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>theodolite_plant</name>
  <version>0.1.0</version>
  <description>Theodolite DC torque motor model (Stribeck friction, stiction, cogging, load) and the plant node that emulates the servo hardware.</description>
  <maintainer email="maintainers@theodolite-servo.invalid">theodolite-servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>theodolite_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
