<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>thor_transition</name>
  <version>0.1.0</version>
  <description>THOR forward transition: FT-b trajectory optimisation (CasADi), lookup tables and FT sequencer.</description>
  <maintainer email="thor-dev@example.invalid">THOR flight stack developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>thor_dynamics</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
