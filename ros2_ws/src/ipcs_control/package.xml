<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipcs_control</name>
  <version>0.1.0</version>
  <description>Hybrid controller node: Tustin friction compensation, DOB, feedback linearization, H-infinity LSDP, swing-up.</description>
  <maintainer email="developers@ipcs-lab.org">ipcs developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ipcs_common</exec_depend>
  <exec_depend>ipcs_msgs</exec_depend>
  <exec_depend>ipcs_model</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <!-- no rosdep key: installed with pip (docs/packaging.md); only the opt-in MPC catch imports it -->
    <pip_depend>highspy</pip_depend>
    <build_type>ament_python</build_type>
  </export>
</package>
