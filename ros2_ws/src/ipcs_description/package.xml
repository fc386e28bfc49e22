<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ipcs_description</name>
  <version>0.1.0</version>
  <description>The rig's robot model: a URDF of the X-Y table and the pendulum (joints of /ipcs/joint_states), an RViz config, and a decimated visualization_msgs/MarkerArray publisher for installs without robot_state_publisher and RViz.</description>
  <maintainer email="developers@ipcs-lab.org">ipcs developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ipcs_common</exec_depend>
  <exec_depend>ipcs_model</exec_depend>
  <exec_depend>ipcs_msgs</exec_depend>
  <!-- Optional, apt installs only: robot_state_publisher and rviz2 (the launch option uses them where found). -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
