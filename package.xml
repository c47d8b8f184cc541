<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gear_bench</name>
  <version>0.1.0</version>
  <description>Emulated steel-POM gear test bench (Xiong et al., Nonlinear Dyn. 2024): rclpy node suite, real-time gear pair model, live DTE analyzer, rosbag2 recorder and model-vs-measurement diagnosis.</description>
  <maintainer email="dev@gear-bench.invalid">gear_bench developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip only (requirements.txt, no rosdep keys): numba, rosbags, mcap, foxglove-sdk (foxglove_bridge),
       websockets (browser driver), dask/distributed, pandas, pyarrow (gear-bench campaign) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
