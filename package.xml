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
  <!-- Every key here resolves on Jazzy / Ubuntu 24.04 (rosdistro's jazzy/distribution.yaml,
       rosdep/base.yaml and rosdep/python.yaml: test/test_rosdep_keys.py, docs/install.md).
       Two are pip rules, which rosdep installs with pip: filterpy (the reference smoother)
       and mcap-ros2-support (bag decoding), which brings mcap, which brings zstandard and
       lz4 (chunk compression). Dask distributed has no key: campaigns run inline without it
       and say so; pip install 'dask[distributed]' for worker processes. -->
  <exec_depend>python3-filterpy-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
