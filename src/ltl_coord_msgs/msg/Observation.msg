# Everything agent i receives at control step k, in one message: its own state and what it senses
# (every other agent within its sensing radius d_con,i, and nothing else). Published by the
# simulator once per agent per control step in the agent's namespace (`/agent_<id>/observation`).
# World frame: right-handed, SI units (REP 103). The neighbour arrays are parallel: element n of
# each describes the same neighbour.

# HMAC-SHA256 tag over this message's bytes, bound to the run and the message's kind
# (ltl_coord_core/auth/tags.py); all zero from a node without the team key. First, so that it is at
# byte 4 of the serialized message [1].
uint8[32] tag
# stamp: simulation time t_k of this step [s]; frame_id: the world frame ("world").
std_msgs/Header header
# Id of the observing agent (as in the scenario file).
uint32 agent_id
# Control step index k (t_k is the stamp: k * control_period unless the simulator shortened a
# hold near contact: the agents' sample-time rule, ltl_coord_core/control/sample_time.py).
uint64 step
# Position x_i of the agent's centre [m].
geometry_msgs/Point position
# Velocity v_i [m/s].
geometry_msgs/Vector3 velocity
# Bounding radius r_i [m].
float64 radius
# Sensing radius d_con,i of the agent [m].
float64 sensing_radius
# Number of goal-reached events answered in the commands of steps < k (lockstep barrier): an agent
# computes u_i(k) only after it has applied this many events [1].
uint32 turns_completed
# Ids of the sensed agents.
uint32[] neighbor_ids
# Positions x_j of the sensed agents' centres [m].
geometry_msgs/Point[] neighbor_positions
# Velocities v_j of the sensed agents [m/s].
geometry_msgs/Vector3[] neighbor_velocities
# Bounding radii r_j of the sensed agents [m].
float64[] neighbor_radii
# Sensing radii d_con,j of the sensed agents [m] (edges use min(d_con,i, d_con,j)).
float64[] neighbor_sensing_radii
