<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pso_tuner</name>
  <version>0.1.0</version>
  <description>Batch closed-loop simulator, scenarios, PSO tuning, plant identification, loop analysis and the tuner node for the theodolite servo.</description>
  <maintainer email="maintainers@theodolite-servo.invalid">theodolite-servo maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>theodolite_common</exec_depend>
  <exec_depend>theodolite_plant</exec_depend>
  <exec_depend>adrc_controller</exec_depend>
  <exec_depend>theodolite_bag</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-scipy</exec_depend>  <!-- differential evolution (optimizers.py) -->
  <exec_depend>python-control-pip</exec_depend>  <!-- rosdep key: pip install control (brings scipy) -->
  <exec_depend>python3-rosbags-pip</exec_depend>  <!-- identify_corpus writes its bags as another tool would -->
  <!-- robust campaigns on a cluster (pso_tuner.distribute), no rosdep key: pip install dask[distributed] -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
