<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>theodolite_bag</name>
  <version>0.1.0</version>
  <description>Recording the servo loop to rosbag2 MCAP, and reading, plotting, exporting and recovering such bags.</description>
  <maintainer email="maintainers@theodolite-servo.invalid">theodolite-servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>theodolite_common</exec_depend>
  <exec_depend>theodolite_plant</exec_depend>
  <exec_depend>adrc_controller</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>  <!-- Pillow: a figure's data read back from its PNG (plot.curves_of) -->
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>  <!-- rosdep key: pip install rosbags -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- mcap (Python module mcap) has no rosdep key: it is on PyPI only, pip install mcap -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
