<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>adrc_controller</name>
  <version>0.1.0</version>
  <description>ADRC (TD, ESO, NLSEF) and NTSM control laws for the theodolite servo, and the 1 kHz controller node.</description>
  <maintainer email="maintainers@theodolite-servo.invalid">theodolite-servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>theodolite_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>theodolite_plant</test_depend>
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
