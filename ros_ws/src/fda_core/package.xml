<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fda_core</name>
  <version>0.1.0</version>
  <description>The pure shared core, free of any middleware: message codes, errors, expressions, signal histories, the nominal models of the text and the NN model files with the nominal controllers and predictor built from them.</description>
  <maintainer email="fda-maintainers@example.com">FDA maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fda_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
