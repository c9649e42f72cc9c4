<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ctr_ros_util</name>
  <version>0.1.0</version>
  <description>What the CTR node packages share: the node entry point's life cycle (start-up errors, Ctrl-C, shutdown); a process harness for their tests and benchmarks.</description>
  <maintainer email="ctr@example.com">CTR project</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ctr_core</exec_depend>
  <!-- harness.py: goal_message builds geometry_msgs/PointStamped goals; TopicProbe's
       rates use numpy -->
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
