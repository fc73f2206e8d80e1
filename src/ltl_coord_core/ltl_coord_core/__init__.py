"""ltl-coord core: LTL plan synthesis, the control law, hybrid switching and the simulation, with no ROS import."""
