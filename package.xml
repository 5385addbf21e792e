<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>greenhouse_ros</name>
  <version>0.3.0</version>
  <description>
    Simulated lettuce greenhouse (van Henten 1994) under economic and neural model-predictive
    control: weather replayer, plant simulator, MPC and metrics nodes on a 900 s simulated clock,
    MCAP logging and offline scoring.
  </description>
  <maintainer email="maintainers@greenhouse-ros.invalid">greenhouse_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every runtime dependency of requirements.txt by its rosdep key (rosdistro's
       rosdep/python.yaml; test/test_package.py keeps the two lists in step). mcap has no
       key of its own: mcap-ros2-support depends on it. The optional l4casadi back-end
       (requirements-l4casadi.txt) has no key and is not declared. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>casadi-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
