# State of one agent at one control step, published by the simulator in the agent's namespace
# (`/agent_<id>/state`). World frame: right-handed, SI units (REP 103).

# stamp: simulation time t_k of this state [s]; frame_id: the world frame ("world").
std_msgs/Header header
# Id of the agent this state belongs to (as in the scenario file).
uint32 agent_id
# Exchange index k of this state (t_k is the stamp: k * control_period unless the simulator
# shortened a hold near contact: the agents' sample-time rule, ltl_coord_core/control/sample_time.py).
uint64 step
# Position x_i of the agent's centre [m].
geometry_msgs/Point position
# Velocity v_i [m/s].
geometry_msgs/Vector3 velocity
# Bounding radius r_i [m].
float64 radius
# Number of goal-reached events answered in the commands of steps < k (lockstep barrier): an agent
# computes u_i(k) only after it has applied this many events.
uint32 turns_completed
