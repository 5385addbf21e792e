<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>greenhouse_ros</name>
  <version>0.1.0</version>
  <description>
    Simulated lettuce greenhouse (van Henten 1994) under economic and neural model-predictive
    control: weather replayer, plant simulator, MPC and metrics nodes on a 900 s simulated clock,
    MCAP logging and offline scoring.
  </description>
  <maintainer email="maintainers@greenhouse-ros.invalid">greenhouse_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
