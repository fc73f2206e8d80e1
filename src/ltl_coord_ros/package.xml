<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ltl_coord_ros</name>
  <version>0.1.0</version>
  <description>ltl-coord ROS 2 helpers shared by the nodes and the CLI: QoS profiles and topic names, the CDR wire codec of the per-step messages, stamp and message/sample conversions, spinning.</description>
  <maintainer email="maintainers@users.noreply.ltlcoord.example">ltl-coord maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ltl_coord_msgs</exec_depend>
  <exec_depend>ltl_coord_core</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
