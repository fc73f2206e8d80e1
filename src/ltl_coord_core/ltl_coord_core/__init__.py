"""ltl-coord core: LTL plan synthesis, the control law, hybrid switching and the simulation.

No ROS import anywhere in this package (a test holds it)."""
