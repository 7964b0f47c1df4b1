<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>thor_control</name>
  <version>0.1.0</version>
  <description>THOR flight control laws: yaw-rate PI lock, collective, cyclic (electronic swashplate), FT-a cascade, cruise.</description>
  <maintainer email="thor-dev@example.invalid">THOR flight stack developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>thor_dynamics</exec_depend>
  <exec_depend>thor_transition</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
