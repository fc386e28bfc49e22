<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipcs_identification</name>
  <version>0.1.0</version>
  <description>Offline identification of the rig from measured data: the model check (ROS-free).</description>
  <maintainer email="developers@ipcs-lab.org">ipcs developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ipcs_model</exec_depend>
  <exec_depend>ipcs_sim</exec_depend>
  <exec_depend>ipcs_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <!-- no rosdep key: installed with pip (docs/packaging.md) -->
    <pip_depend>rosbags</pip_depend>
    <build_type>ament_python</build_type>
  </export>
</package>
