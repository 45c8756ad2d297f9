<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fda_bringup</name>
  <version>0.1.0</version>
  <description>Runs of the FDA graph: recorder to MCAP bags, in-process and multi-process runs, summaries, benchmarks.</description>
  <maintainer email="fda-maintainers@example.com">FDA maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fda_msgs</exec_depend>
  <exec_depend>fda_core</exec_depend>
  <exec_depend>fda_ros</exec_depend>
  <exec_depend>fda_plant</exec_depend>
  <exec_depend>fda_diagnosis</exec_depend>
  <exec_depend>fda_regulator</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>  <!-- the run's plots -->
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-ros2</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the live view: pip foxglove-sdk (requirements/python.txt), imported as foxglove -->
  <exec_depend>foxglove</exec_depend>
  <!-- the bags: pip packages (requirements/python.txt), no rosdep key in every distribution -->
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-mcap-ros2</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
