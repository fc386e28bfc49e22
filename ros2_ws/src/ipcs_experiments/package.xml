<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipcs_experiments</name>
  <version>0.1.0</version>
  <description>The paper's experiments and the demo on the simulated rig: definitions, metrics, full-stack runs, report.</description>
  <maintainer email="developers@ipcs-lab.org">ipcs developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ipcs_common</exec_depend>
  <exec_depend>ipcs_msgs</exec_depend>
  <exec_depend>ipcs_model</exec_depend>
  <exec_depend>ipcs_control</exec_depend>
  <exec_depend>ipcs_sim</exec_depend>
  <exec_depend>ipcs_driver</exec_depend>
  <exec_depend>ipcs_identification</exec_depend>
  <exec_depend>ipcs_bringup</exec_depend>
  <exec_depend>ipcs_tools</exec_depend>
  <exec_depend>ipcs_card</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <!-- no rosdep key: installed with pip (docs/packaging.md) -->
    <pip_depend>rosbags</pip_depend>
    <build_type>ament_python</build_type>
  </export>
</package>
