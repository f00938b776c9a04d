<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hydraulics_hil</name>
  <version>0.1.0</version>
  <description>Hardware-in-the-loop stack for hydraulic pumps and actuators: plant simulation,
    controllers, a SocketCAN bridge to the test rig, and sim-to-real gap diagnosis.</description>
  <maintainer email="hydraulics-hil@example.com">hydraulics_hil developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- not in rosdep's base keys; installed from PyPI (requirements.lock) -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-cantools</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
