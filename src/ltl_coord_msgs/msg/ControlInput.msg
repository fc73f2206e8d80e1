# One agent's control input u_i answering one simulation step, published by the agent node
# (`/agent_<id>/control`). Held constant by the simulator from t_k to the next sample time
# (lockstep: t_k plus the smallest hold the team's agents request, ltl_coord_core/control/sample_time.py).

uint8 MODE_PASSIVE=0
uint8 MODE_ACTIVE=1
# Value of event_turn when no goal-reached event was emitted at this step.
int64 NO_EVENT=-1

# HMAC-SHA256 tag over this message's bytes, bound to the run and the message's kind
# (ltl_coord_core/auth/tags.py); all zero from a node without the team key. First, so that it is at
# byte 4 of the serialized message [1].
uint8[32] tag
# stamp: simulation time t_k of the step answered [s].
std_msgs/Header header
# Id of the commanding agent.
uint32 agent_id
# Control step index k this command answers.
uint64 step
# Control input u_i [N].
geometry_msgs/Vector3 force
# Mode md_i used to compute u_i: MODE_PASSIVE or MODE_ACTIVE.
uint8 mode
# Turn number of the goal-reached event the agent emitted at this step, or NO_EVENT.
int64 event_turn
# The controller state behind u_i, for the simulator's record (AgentStatus carries the same at a
# lower rate): adaptation estimate a_hat_i(t_k) [N*s/m^2 for fbar in m] ...
float64 a_hat
# ... cycle counter kappa_i (1..N) ...
uint32 kappa
# ... plan index s_i of the goal (0-based over prefix then suffix steps) ...
uint32 plan_index
# ... and distance from the agent's centre to that goal point [m].
float64 goal_distance
# a_hat_i(t_{k+1}) after eq. (4), what a restarted agent resumes with [N*s/m^2 for fbar in m].
float64 a_hat_next
# Hold the agent requests from t_k: its next sample time is t_k + hold_ns, a control period
# shortened near contact by its sample-time rule (ltl_coord_core/control/sample_time.py) [ns].
uint64 hold_ns
# True when even the shortest hold T / 2^J does not meet that rule (the request is T / 2^J) [1].
bool hold_saturated
# The onboard failsafe law of the robot (ltl_coord_core/control/failsafe.py), applied by the
# simulator to its current state once this command is held past held_age_max (or at once when
# `brake`): u_fs = failsafe_gravity - failsafe_kv v_i - failsafe_kp (x_i - x_hold), x_hold = where
# the robot was when it began to brake. All zero: the passive zero force.
# g_hat_i, the gravity the law holds against [N] ...
geometry_msgs/Vector3 failsafe_gravity
# ... the damping gain K_v [N*s/m] ...
float64 failsafe_kv
# ... the position gain K_p [N/m] ...
float64 failsafe_kp
# ... and the distance from x_hold the braked robot stays within, as the agent states it [m].
float64 failsafe_stop_distance
# True: apply the failsafe law from now on (the agent's watchdog: it knows nothing current) [1].
bool brake
# Commands this agent's process has published so far, this one included (1 for its first): in
# realtime, where per-step traffic is best-effort, the simulator tells from the gap between two
# commands it received how many of the observations in between the agent answered (their commands
# were lost on the link) and how many never reached it (sim/answer_ledger.py); 0: not counted [1].
uint64 commands_sent
