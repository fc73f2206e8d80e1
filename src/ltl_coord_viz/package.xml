<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ltl_coord_viz</name>
  <version>0.1.0</version>
  <description>ltl-coord live view: a node that serves the observer topics of a running team to Foxglove over the Foxglove WebSocket protocol (foxglove-sdk); the scene comes from ltl_coord_core.scene.</description>
  <maintainer email="maintainers@users.noreply.ltlcoord.example">ltl-coord maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>ltl_coord_msgs</exec_depend>
  <exec_depend>ltl_coord_core</exec_depend>
  <exec_depend>ltl_coord_ros</exec_depend>
  <!-- the .msg definition text of the ros2msg schemas (ltl_coord_ros.msg_definition) -->
  <exec_depend>ltl_coord_cli</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
