<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>theodolite_report</name>
  <version>0.1.0</version>
  <description>The report that reproduces the paper's scenarios S1..S4 on the batch simulator.</description>
  <maintainer email="maintainers@theodolite-servo.invalid">theodolite-servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>theodolite_common</exec_depend>
  <exec_depend>theodolite_plant</exec_depend>
  <exec_depend>adrc_controller</exec_depend>
  <exec_depend>pso_tuner</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- the paper study's plants on a Dask cluster (theodolite-paper-plant, option dask), no rosdep key: pip install dask[distributed] -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
