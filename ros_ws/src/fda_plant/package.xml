<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fda_plant</name>
  <version>0.1.0</version>
  <description>Simulated plants of the text with injectable failures and measurement noise, and the plant node.</description>
  <maintainer email="fda-maintainers@example.com">FDA maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fda_msgs</exec_depend>
  <exec_depend>fda_core</exec_depend>
  <exec_depend>fda_ros</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
