<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipcs_tools</name>
  <version>0.1.0</version>
  <description>Stand-ins for ros2cli where none is installed: topic echo and hz, a rosbag2 recorder, the ros2 shim.</description>
  <maintainer email="developers@ipcs-lab.org">ipcs developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ipcs_msgs</exec_depend>
  <exec_depend>ipcs_common</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rmw_dds_common</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <!-- no rosdep key: installed with pip (docs/packaging.md) -->
    <pip_depend>rosbags</pip_depend>
    <build_type>ament_python</build_type>
  </export>
</package>
