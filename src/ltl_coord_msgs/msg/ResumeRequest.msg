# A (re)started agent node asks the simulator to resume (`/agent_<id>/resume`), repeated until
# the agent answers its first step; the simulator ignores it before time starts. The answer is a
# Restore on `/agent_<id>/restore`, the run's goal events again on `/events`, and the current
# step's state and sensing again when the agent has not answered that step.
#
# Why messages of their own and not a ROS 2 service: the answer may be due long after the
# request (time has not started yet, the simulator answers when it does), which a service
# callback cannot defer; the request is repeated until the first answer, which a reliable
# topic does without client bookkeeping; and the per-step topics and wait sets stay as they were,
# so lockstep runs stay bit-identical (resume and restore never carry or delay a command).

# HMAC-SHA256 tag over this message's bytes, bound to the run and the message's kind
# (ltl_coord_core/auth/tags.py); all zero from a node without the team key. First, so that it is at
# byte 4 of the serialized message [1].
uint8[32] tag
# stamp: wall/ROS time the request was sent [s] (informative only).
std_msgs/Header header
# Id of the agent asking [1].
uint32 agent_id
# Drawn at random by the agent process at its start; the Restore answering this request carries
# it back, so a Restore recorded earlier (another process's) is refused [1].
uint64 request_id
