"""The ltl-coord simulator node: the team's dynamics on ROS 2."""
