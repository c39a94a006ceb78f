<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>og_planner</name>
  <version>0.1.0</version>
  <description>Path planning under observation uncertainty: observability-Gramian, SFIM and T-LQG
    objectives (Rafieisakhaei, Chakravorty, Kumar, CDC 2017), a planner node, an EKF tracker node
    executing plans with LQG feedback, and tools to compare planned and executed covariance.</description>
  <maintainer email="dev@og-planner.local">og_planner developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>og_interfaces_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- rosbags has no rosdep key: install it with pip (requirements.txt; filterpy there is the
       tests' independent reference for the EKF update). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
