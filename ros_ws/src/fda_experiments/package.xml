<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fda_experiments</name>
  <version>0.1.0</version>
  <description>Experiments apart from the run path: the reproduction report, detection tuning, benchmarks, the robustness campaign, chapter V identification and the training of the off-line NN models.</description>
  <maintainer email="fda-maintainers@example.com">FDA maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fda_msgs</exec_depend>
  <exec_depend>fda_core</exec_depend>
  <exec_depend>fda_ros</exec_depend>
  <exec_depend>fda_plant</exec_depend>
  <exec_depend>fda_diagnosis</exec_depend>
  <exec_depend>fda_regulator</exec_depend>
  <exec_depend>fda_bringup</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-dask</exec_depend>  <!-- campaigns on a cluster; pip: dask==2026.11.0 -->
  <exec_depend>python3-distributed</exec_depend>  <!-- pip: distributed==2026.11.0 -->
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-torch</exec_depend>  <!-- training and bench; pip: torch==2.13.0, CPU -->
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
