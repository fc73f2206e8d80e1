<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ltl_coord_sim</name>
  <version>0.1.0</version>
  <description>ltl-coord simulator node: integrates the uncertain 2nd-order dynamics of the team on ROS 2 and relays goal events (the physics comes from ltl_coord_core).</description>
  <maintainer email="maintainers@users.noreply.ltlcoord.example">ltl-coord maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ltl_coord_msgs</exec_depend>
  <exec_depend>ltl_coord_core</exec_depend>
  <exec_depend>ltl_coord_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
