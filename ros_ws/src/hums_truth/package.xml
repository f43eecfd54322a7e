<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hums_truth</name>
  <version>0.1.0</version>
  <description>Rotor truth models (rigid articulated rotor with fuselage, elastic hingeless blade) and the truth node</description>
  <maintainer email="hums@example.invalid">HUMS team</maintainer>
  <license>Apache-2.0</license>

  <!-- Every import of the package has a dependency here (rosdep keys); a Python package that
       only comes from pip is named in a comment and pinned in the repository's requirements.txt:
       numba (+ llvmlite), the compiled truth equations (fast_eom.py). -->
  <exec_depend>hums_runtime</exec_depend>
  <exec_depend>hums_sensors</exec_depend>
  <exec_depend>hums_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
