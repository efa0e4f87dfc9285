<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ladle_twin_ros</name>
  <version>0.1.0</version>
  <description>Live digital twin of a hot-metal charging crane pouring a ladle into a BOS converter
    (after Popov and Griffiths 2024): PyBullet crane model, joint friction, pouring flow and
    load-cell comparison as ROS 2 nodes.</description>
  <maintainer email="ladle-twin@example.com">ladle_twin_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- the offline pour's inner loop is C (core/pour_kernel.c), compiled as the package builds -->
  <buildtool_depend>python3-setuptools</buildtool_depend>
  <build_depend>python3-dev</build_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ladle_twin_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- the launcher's forked nodes show their own command line to ps and pgrep -->
  <exec_depend>python3-setproctitle</exec_depend>
  <!-- the charge history (SQLite built in; for PostgreSQL also psycopg 3: pip install psycopg[binary]) -->
  <exec_depend>python3-sqlalchemy</exec_depend>
  <!-- the charge history as Parquet files (PyPI: pyarrow) -->
  <exec_depend>python3-pyarrow-pip</exec_depend>
  <!-- `ladle-twin batch` on Dask distributed (PyPI: dask, distributed) -->
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <!-- From PyPI (rosdep pip keys; if your rosdep sources lack them:
       pip install pybullet==3.2.7 rosbags==0.11.9 mcap==1.6.0 asyncua==2.1.0 foxglove-sdk==0.30.3):
       the physics engine, bag reading, MCAP writing (with CRCs), the PLC bridge / HMI server
       (OPC UA), and the Foxglove server. -->
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-asyncua-pip</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- core.brent is tested against SciPy's bounded minimize_scalar -->
  <test_depend>python3-scipy</test_depend>
  <!-- tests only, from PyPI: pip install pytest-timeout websockets mcap-ros2-support -->
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-mcap-ros2-support-pip</test_depend>
  <!-- the interop tests' OPC UA peers of another stack (node-opcua from npm, test/opcua_js);
       they skip without it -->
  <test_depend>nodejs</test_depend>
  <test_depend>npm</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
