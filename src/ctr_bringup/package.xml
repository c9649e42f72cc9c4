<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctr_bringup</name>
  <version>0.1.0</version>
  <description>Parameters, launch file, launcher and bag recorder of the CTR stack.</description>
  <maintainer email="ctr@example.com">CTR project</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ctr_core</exec_depend>
  <!-- the recorder imports the recorded message classes by name -->
  <exec_depend>ctr_interfaces</exec_depend>
  <!-- started by the launch file and ctr_launch -->
  <exec_depend>ctr_sim_node</exec_depend>
  <exec_depend>ctr_policy_node</exec_depend>
  <exec_depend>ctr_trajectory_node</exec_depend>
  <!-- started with the shipped config by rviz:=true -->
  <exec_depend>rviz2</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
