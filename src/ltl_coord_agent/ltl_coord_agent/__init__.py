"""The ltl-coord agent node: one agent of the team on ROS 2."""
