<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hums_mmae</name>
  <version>0.1.0</version>
  <description>MMAE filter bank, decisions, Monte Carlo, statistical experiment; MMAE and ground-station nodes</description>
  <maintainer email="hums@example.invalid">HUMS team</maintainer>
  <license>Apache-2.0</license>

  <!-- Every import of the package has a dependency here: a rosdep key where one exists, else
       (below, one "pip:" line each, read by tests/workspace/test_package_deps.py) the pip name,
       pinned in the repository's requirements.txt or requirements-build.txt. -->
  <!-- pip-only Python packages (no rosdep key):
       pip: rosbags              bag I/O (tools/bagio.py)
       pip: zstandard            compressed bag chunks (tools/bagio.py)
       pip: distributed          the study's Dask scheduler (study/runner.py, bench/main.py; dask with it)
       pip: filterpy             the benchmark's peer filter (bench/core.py)
       pip: numba                the live single-run step (core/live_step.py; llvmlite with it)
       pip: psycopg              the ground station's PostgreSQL store (nodes/ground_station_pg.py)
       pip: foxglove-sdk         optional Foxglove bridge of `hums monitor` (import foxglove)
  -->
  <exec_depend>hums_truth</exec_depend>
  <exec_depend>hums_sensors</exec_depend>
  <exec_depend>hums_runtime</exec_depend>
  <exec_depend>hums_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <!-- tests/ros (hums_mmae's tier) also imports ament_index_python and the message packages;
       mcap and mcap-ros2-support (pip, requirements.txt) read the bags independently. -->
  <test_depend>ament_index_python</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>diagnostic_msgs</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
