<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ltl_coord_core</name>
  <version>0.1.0</version>
  <description>ltl-coord core, with no ROS import: LTL parser, LTL-to-Buchi translator, product and optimal lasso plans; the decentralized control law and adaptation; the hybrid switching strategy; scenario files; the uncertain dynamics, integration, monitors, the team stepper and the in-process run.</description>
  <maintainer email="maintainers@users.noreply.ltlcoord.example">ltl-coord maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-lark</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- package_share: the default scenario is found through the ament index -->
  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
