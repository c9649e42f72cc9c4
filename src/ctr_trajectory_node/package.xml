<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctr_trajectory_node</name>
  <version>0.1.0</version>
  <description>Streams line, circle or waypoint goals for the tip of a concentric tube robot.</description>
  <maintainer email="ctr@example.com">CTR project</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ctr_core</exec_depend>
  <exec_depend>ctr_ros_util</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
