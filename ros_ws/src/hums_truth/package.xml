<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hums_truth</name>
  <version>0.1.0</version>
  <description>Rotor truth models (rigid articulated rotor with fuselage, elastic hingeless blade) and the truth node</description>
  <maintainer email="hums@example.invalid">HUMS team</maintainer>
  <license>Apache-2.0</license>

  <!-- Every import of the package has a dependency here: a rosdep key where one exists, else
       (below, one "pip:" line each, read by tests/workspace/test_package_deps.py) the pip name,
       pinned in the repository's requirements.txt. -->
  <!-- pip-only Python packages (no rosdep key):
       pip: numba                the compiled truth equations (rigid/fast_eom.py; llvmlite with it)
  -->
  <exec_depend>hums_runtime</exec_depend>
  <exec_depend>hums_sensors</exec_depend>
  <exec_depend>hums_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <!-- tf2_msgs: the truth node's tf_static (the frames of frames.py, converted by
       hums_sensors.messages); not in the PyPI ROS 2 wheels: make setup builds it into the venv
       from ros_ws/vendor/tf2_msgs -->
  <exec_depend>tf2_msgs</exec_depend>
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
