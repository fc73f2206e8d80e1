# An agent's plan (paper, section III-A): prefix steps, then suffix steps repeated forever.
# Published once by the agent node on `/agent_<id>/plan` (reliable, transient-local).

# stamp: time the plan was synthesised (simulation time) [s].
std_msgs/Header header
# Id of the agent.
uint32 agent_id
# The task formula, as written in the scenario file.
string formula
# Prefix steps, visited once.
PlanStep[] prefix
# Suffix steps, repeated forever (at least one).
PlanStep[] suffix
# Travel from the start through the prefix to the first suffix step [m].
float64 prefix_cost
# Travel of one full loop of the suffix [m].
float64 suffix_cost
# prefix_cost + beta * suffix_cost [m].
float64 total_cost
# Weight of the suffix cost in total_cost [1].
float64 beta
