<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sdc_guidance</name>
  <version>0.1.0</version>
  <description>
    Uncertainty-anticipating stochastic optimal feedback guidance for autonomous vehicles:
    Markov chain approximation policy tables, a Dubins-vehicle target tracker, a stochastic
    kinematics simulator and an MCAP recorder.
  </description>
  <maintainer email="sdc-guidance@example.com">sdc_guidance maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- managed nodes: rclpy.lifecycle and its ~/change_state, ~/get_state services -->
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_lifecycle</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- the compiled formation smoother; optional at run time (the NumPy path is the fallback) -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- MCAP chunk compression (recorder compression:=zstd / lz4) -->
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <!-- sdc-guidance campaign: Dask distributed (Debian/Ubuntu package python3-distributed) -->
  <exec_depend>python3-distributed</exec_depend>
  <!-- not in rosdep's Debian keys on every platform: installed with pip (requirements.txt) -->
  <exec_depend>python3-filterpy-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
