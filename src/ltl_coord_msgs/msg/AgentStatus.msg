# Status of one agent's hybrid controller, published by the agent node (`/agent_<id>/status`).

uint8 MODE_PASSIVE=0
uint8 MODE_ACTIVE=1

# HMAC-SHA256 tag over this message's bytes, bound to the run and the message's kind
# (ltl_coord_core/auth/tags.py); all zero from a node without the team key. First, so that it is at
# byte 4 of the serialized message [1].
uint8[32] tag
# stamp: simulation time of the step this status describes [s].
std_msgs/Header header
# Id of the agent.
uint32 agent_id
# Control step index k.
uint64 step
# Priority pr_i (1..N, 1 = first).
uint32 priority
# Cycle counter kappa_i (1..N); the agent is active iff kappa == priority.
uint32 kappa
# Plan index s_i of the current goal (0-based over prefix then suffix steps).
uint32 plan_index
# Number of goal-reached events applied so far.
uint32 turns_applied
# Mode md_i: MODE_PASSIVE or MODE_ACTIVE.
uint8 mode
# Name of the current goal point.
string goal_point
# Position of the current goal point [m].
geometry_msgs/Point goal_position
# Distance from the agent's centre to the goal point [m].
float64 goal_distance
# Adaptation estimate a_hat_i of the unknown constant a_i of Assumption 1 [N*s/m^2 for fbar in m].
float64 a_hat
# Smallest collision barrier value beta_col over the sensed neighbours [1] (beta_col_bar if none).
float64 min_beta_col
# Smallest connectivity barrier value beta_con over the initial neighbours [1].
float64 min_beta_con
# Incoming messages dropped as invalid or non-finite since start.
uint32 dropped_messages
# Goal events this agent could not apply since start (Algorithm 1 would leave the team's
# kappa/turn sequence: a second, different event of an applied turn, an event from an agent
# whose turn it is not, ...) [1]. The simulator records each as a `hybrid_conflict` violation and
# stops the run; a status is sent at every new conflict.
uint32 event_conflicts
# The newest of those conflicts (unset while event_conflicts is 0): the rejected event's turn [1],
# ...
uint32 conflict_turn
# ... the agent it names [1], ...
uint32 conflict_agent
# ... its time t_k [s] ...
float64 conflict_time
# ... and why it could not be applied.
string conflict_reason
# Messages this agent refused for their tag since start (ltl_coord_core/auth/tags.py), parallel
# arrays: topic (as resolved by the agent), reason and count [1].
string[] rejected_topics
string[] rejected_reasons
uint32[] rejected_counts
