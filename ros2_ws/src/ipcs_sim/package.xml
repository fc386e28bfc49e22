<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipcs_sim</name>
  <version>0.1.0</version>
  <description>Simulated rig: stand-in card and plant on the CAN bus, and the ROS-free simulate().</description>
  <maintainer email="developers@ipcs-lab.org">ipcs developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ipcs_common</exec_depend>
  <exec_depend>ipcs_msgs</exec_depend>
  <exec_depend>ipcs_model</exec_depend>
  <exec_depend>ipcs_card</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
