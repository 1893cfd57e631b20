<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dtdo_attitude</name>
  <version>0.5.0</version>
  <description>
    Quadrotor attitude control with a discrete-time disturbance observer (DTDO) and a discrete
    backstepping law, tolerant of actuator faults: ROS-free core, ROS 2 nodes (controller,
    real-time plant simulator, reference, MCAP recorder), offline simulator and analysis.
  </description>
  <maintainer email="dtdo-attitude@users.noreply.github.com">dtdo_attitude developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- The installed launch files (launch/*.launch.py). -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- pip only, no rosdep key: mcap, mcap-ros2-support (recorder, bag analysis), pyulog
       (PX4's log: SIH's ground truth in `dtdo bench px4`); pinned in requirements.txt. -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- pip only, no rosdep key: rosbags (independent bag reader), rotorpy (the rigid-body
       plant's peer implementation); pinned in requirements.txt. -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
