<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>planner_scp</name>
  <version>0.1.0</version>
  <description>
    Learning-accelerated GuSTO trajectory planner for the Astrobee free-flyer (OSQP subproblems,
    neural-network warm starts), a stand-in choreographer, an in-process 6-DOF simulator, MCAP
    logging, a scripted ISS test-session replay and bag-based post-flight analysis.
  </description>
  <maintainer email="maintainers@planner-scp.invalid">planner_scp maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 (test/architecture/test_package_xml.py checks these against the imports) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <!-- the launch files -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- Python: the solver, files and bags -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-osqp-pip</exec_depend>
  <exec_depend>python3-qdldl-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <!-- Python: learned warm starts (pip extra "learning"), dataset generation ("dataset"), figures ("analysis") -->
  <exec_depend>python3-torch-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-joblib</exec_depend>
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
