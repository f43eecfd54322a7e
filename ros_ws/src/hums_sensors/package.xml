<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hums_sensors</name>
  <version>0.1.0</version>
  <description>HUMS sensor models: tip response, hub loads, fuselage accelerometers, tacho</description>
  <maintainer email="hums@example.invalid">HUMS team</maintainer>
  <license>Apache-2.0</license>

  <!-- Every import of the package has a dependency here (rosdep keys). The sensor models need
       numpy only; messages.py (the ROS adapter) imports the message packages, not rclpy. -->
  <exec_depend>hums_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <!-- tf2_msgs: messages.tf_message, the static frames' TFMessage (imported only when called;
       the project venv builds it from ros_ws/vendor/tf2_msgs) -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
