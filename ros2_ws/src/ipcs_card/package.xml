<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipcs_card</name>
  <version>0.1.0</version>
  <description>The rig's 4-axis motion card on CAN: the ROS-free frame protocol, its parameters and the python-can bus.</description>
  <maintainer email="developers@ipcs-lab.org">ipcs developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ipcs_common</exec_depend>
  <exec_depend>ipcs_model</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <!-- no rosdep key: installed with pip (docs/packaging.md) -->
    <pip_depend>python-can-remote</pip_depend>
    <build_type>ament_python</build_type>
  </export>
</package>
