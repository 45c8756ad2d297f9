<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fda_ros</name>
  <version>0.1.0</version>
  <description>The ROS layer the nodes share: QoS profiles, declared parameters, topic names, the lean executor, publisher-verified subscriptions, the per-run domain id and the node main loop.</description>
  <maintainer email="fda-maintainers@example.com">FDA maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fda_core</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
