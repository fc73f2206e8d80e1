# What one agent senses at one control step: every other agent within its sensing radius d_con,i,
# and nothing else. Published by the simulator in the sensing agent's namespace (`/agent_<id>/sensing`).
# The arrays are parallel: element n describes the same neighbour.

# stamp: simulation time t_k [s]; frame_id: the world frame ("world").
std_msgs/Header header
# Id of the sensing agent.
uint32 agent_id
# Control step index k.
uint64 step
# Sensing radius d_con,i of the sensing agent [m].
float64 sensing_radius
# Ids of the sensed agents.
uint32[] neighbor_ids
# Positions of the sensed agents' centres [m].
geometry_msgs/Point[] positions
# Bounding radii r_j of the sensed agents [m].
float64[] radii
# Sensing radii d_con,j of the sensed agents [m] (edges use min(d_con,i, d_con,j)).
float64[] sensing_radii
