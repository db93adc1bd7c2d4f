<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pff_ros</name>
  <version>0.1.0</version>
  <description>Programmable force fields for distributed manipulation: plan, compile and execute
    sensorless field strategies on planar actuator arrays (MEMS arrays, microcilia, vibratory plates).</description>
  <maintainer email="maintainers@pff-ros.invalid">pff_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-jsonschema</exec_depend>
  <!-- pymunk (Chipmunk2D) has no rosdep key: pip install pymunk (requirements.txt) -->
  <!-- numba (optional; Debian/Ubuntu package python3-numba, pip install numba): compiles
       the integration kernels (bitwise the numpy forms): contact runs about twice and
       radial planning three times as fast; numpy without it -->
  <!-- jsonschema-rs (optional, no rosdep key): pip install jsonschema-rs checks strategies
       about 300 times faster; without it jsonschema checks them all -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
