<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fsmc_ros</name>
  <version>0.1.0</version>
  <description>
    Fuzzy sliding mode trajectory tracking for differential-drive robots (GFTSM angular law,
    fuzzy exponential-reaching linear law, exponential sliding mode torque law), with a
    disturbed simulated plant, MCAP recording and log analysis.
  </description>
  <maintainer email="fsmc-ros@example.com">fsmc_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- the live view's RViz markers (nodes/live_view.py) -->
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>python3-packaging</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <!-- the compiled closed loop (core/kernel.py); rosdep key python3-numba -->
  <exec_depend>python3-numba</exec_depend>
  <!-- scikit-fuzzy and mcap have no rosdep keys in Jazzy: pip install scikit-fuzzy mcap -->
  <!-- mujoco: the physics plant (fsmc_ros/physics, plant.model: mujoco), DeepMind's engine
       from its official wheels; no rosdep key for it was verified: pip install mujoco, as
       setup.py does. Only the physics plant imports it. -->
  <!-- dask.distributed: fsmc study / tune / analyze on a Dask cluster (scheduler and workers
       started by the user, see the README); imported only when a scheduler is given, so the
       nodes never need it. Not an exec_depend: no rosdep key for it was verified (Debian
       ships python3-distributed); pip install 'dask[distributed]', as setup.py does. -->

  <!-- foxglove-sdk: the live view's Foxglove WebSocket server (nodes/foxglove_server.py),
       Foxglove's own implementation of the protocol (foxglove-websocket is deprecated in
       its favour). Not an exec_depend: no rosdep key for it was verified (it is on PyPI
       only); pip install foxglove-sdk, as setup.py does. -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
