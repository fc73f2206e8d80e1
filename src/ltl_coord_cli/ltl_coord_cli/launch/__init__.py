"""Starting and supervising a team: one OS process per node, on this machine or on virtual hosts.

`orchestrate.run_distributed` is the launch, a sequence of stages (domain, hosts, team key,
discovery server, processes, discovery, recording, start, supervision, teardown); the other
modules are what the stages use: `options` (what a run is asked to do), `node_commands`,
`processes`, `dds`, `discovery` (`--discovery`, the run's discovery server), `observer`,
`progress`, `interrupt`, `hosts`, `fault_spec` and `fault_injection`, `domain_lease`,
`shm_cleanup`, `recording` and `ros_graph` (the live ROS graph, also for `topic`, `node`, `bag`),
`rate_budget` and `team_size` (what this machine can run, refused before anything starts), `sros2`.

May import: the core, `ltl_coord_ros`, the ROS packages, `outputs/` and `errors`; never
`commands/`, `bench/` or `campaign/`.
"""
