"""The `ltl-coord` command-line interface, in layers (each may import only those below it):

- `main`: the entry point; every verb and every layer's error types;
- `commands/`: one module per verb, argument parsing and printing only;
- `bench/`: the benchmarks (campaigns among them);
- `campaign/`: randomized safety campaigns on Dask;
- `launch/`: starting and supervising a team of ROS processes (orchestration, virtual hosts,
  faults, domains, shared memory, recording, graph observation, rate budget, team size);
- `outputs/`: what a run writes and how it is read back, checked and shown (run files, figures,
  animation, report, checker, bag reading); no rclpy and no launch code;
- `errors`: the one user-facing error type, importable from every layer.

All of it stands on `ltl_coord_core` (pure Python), which imports none of it.
"""
