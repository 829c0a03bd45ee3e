<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ride_vibration</name>
  <version>0.1.0</version>
  <description>
    Real-time prediction of the vertical vibration of a railway carbody (centre and above both
    bogies) from train speed and track irregularity, with streaming ride-comfort estimates
    (EN 12299 Cc_z and N_MV,z, Sperling Wz), MCAP session recording and offline PSD analysis.
  </description>
  <maintainer email="ride-vibration@example.com">ride_vibration developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- ride-vibration fleet: Dask's distributed scheduler -->
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <!-- its dashboard (rosdistro's rosdep key for bokeh is the pip one) -->
  <exec_depend>python-bokeh-pip</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
