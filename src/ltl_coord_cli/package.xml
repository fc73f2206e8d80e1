<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ltl_coord_cli</name>
  <version>0.1.0</version>
  <description>The ltl-coord command line: orchestrates a team (one process per node), plans, checks and plots run directories, inspects a live team (topics, nodes, bags) and runs the benchmarks.</description>
  <maintainer email="maintainers@users.noreply.ltlcoord.example">ltl-coord maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>ltl_coord_msgs</exec_depend>
  <exec_depend>ltl_coord_core</exec_depend>
  <exec_depend>ltl_coord_ros</exec_depend>
  <exec_depend>ltl_coord_agent</exec_depend>
  <exec_depend>ltl_coord_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <exec_depend>python3-mcap</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
