# "Goal reached" event of the hybrid strategy (paper, Algorithm 1): the active agent reached its
# current plan point and provided the plan step's services. Broadcast on the team topic `/events`
# (reliable, transient-local) and applied once by every agent (idempotent by turn).

# HMAC-SHA256 tag over this message's bytes, bound to the run and the message's kind
# (ltl_coord_core/auth/tags.py); all zero from a node without the team key. First, so that it is at
# byte 4 of the serialized message [1].
uint8[32] tag
# stamp: simulation time at which the goal was reached [s].
std_msgs/Header header
# Id of the agent that reached its goal.
uint32 agent_id
# Global turn number: how many goals the team completed before this one (0-based).
uint32 turn
# Control step index at which the goal was reached.
uint64 step
# The agent's plan index s_i of the goal reached (0-based over prefix then suffix steps).
uint32 plan_index
# Name of the point of interest reached.
string point
# Position of the point of interest [m].
geometry_msgs/Point position
# Services provided there (the plan step's services).
string[] services
