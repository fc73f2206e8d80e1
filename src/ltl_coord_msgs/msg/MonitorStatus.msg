# The simulator's invariant monitor over every integration sub-step up to `step`
# (published on `/monitor`).

# stamp: simulation time [s].
std_msgs/Header header
# Control step index k.
uint64 step
# Smallest clearance ||x_i - x_j|| - (r_i + r_j) since start [m] (negative = overlap).
float64 min_clearance
# Agent ids of the pair with the smallest clearance.
uint32[2] min_clearance_pair
# Largest ratio ||x_i - x_j|| / min(d_con,i, d_con,j) over the initial edges since start [1].
float64 max_edge_ratio
# Agent ids of the initial edge with the largest ratio.
uint32[2] max_edge_pair
# Number of collision violations recorded since start.
uint32 collisions
# Number of connectivity breaks of initial edges recorded since start.
uint32 connectivity_breaks
# Number of sub-steps with a non-finite (NaN/Inf) state since start.
uint32 nonfinite
# Commands that arrived after their step was integrated (realtime mode) since start.
uint32 late_commands
# Steps integrated with a missing command held from before (realtime mode) since start.
uint32 missing_commands
# Realtime, over the last share_window seconds of wall time: share of the expected commands (one per
# agent per step) that were missing at their step [1] ...
float64 missing_share
# ... and that arrived after their step [1].
float64 late_share
# Wall time the two shares cover [s].
float64 share_window
# Agents missing more than 5% of the steps in that window (while sending commands) [id].
uint32[] slow_agents
# Held commands replaced by their failsafe law since start (older than the bound).
uint32 expired_commands
# Sim seconds per wall second the simulator runs at now (realtime; lowered on overload) [1].
float64 rate
# Agents whose robot brakes on its failsafe law over the hold from `step` (their commands stopped:
# ltl_coord_core/control/failsafe.py) [id].
uint32[] braked_agents
