# The simulator's answer to a ResumeRequest (`/agent_<id>/restore`, reliable): the last command
# of this agent it accepted, from which a restarted process resumes (kappa_i and s_i are rebuilt
# from the event history), or a fresh start when it accepted none. A message of its own, not a
# service: see ResumeRequest.msg.

# HMAC-SHA256 tag over this message's bytes, bound to the run and the message's kind
# (ltl_coord_core/auth/tags.py); all zero from a node without the team key. First, so that it is at
# byte 4 of the serialized message [1].
uint8[32] tag
# stamp: simulation time t of the step of that command [s] (unset on a fresh start).
std_msgs/Header header
# Id of the agent [1].
uint32 agent_id
# The request_id of the ResumeRequest this answers [1].
uint64 request_id
# True: no command of this agent was accepted yet; start from the scenario's initial values
# (the fields below are unset).
bool fresh_start
# Control step index of the last accepted command [1].
uint64 step
# a_hat_i(t_{step + 1}) that command carried, after eq. (4) [N*s/m^2 for fbar in m].
float64 a_hat_next
# Cycle counter kappa_i of that command (1..N) [1], for the log.
uint32 kappa
# Plan index s_i of that command (0-based over prefix then suffix steps) [1], for the log.
uint32 plan_index
