<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>theodolite_foxglove</name>
  <version>0.1.0</version>
  <description>The running servo loop in the Foxglove app over its WebSocket protocol, and Foxglove layouts for live and recorded runs.</description>
  <maintainer email="maintainers@theodolite-servo.invalid">theodolite-servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>theodolite_common</exec_depend>
  <exec_depend>theodolite_plant</exec_depend>
  <exec_depend>adrc_controller</exec_depend>
  <exec_depend>theodolite_bag</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-websockets</exec_depend>  <!-- theodolite_foxglove.probe, the protocol test client -->
  <!-- foxglove-sdk (Python module foxglove) has no rosdep key: it is on PyPI only, pip install foxglove-sdk -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-numpy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
