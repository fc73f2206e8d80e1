"""Randomized safety campaigns: many generated scenarios, each run in-process, on a Dask cluster.

A campaign of seed S and K runs executes run k = 0..K-1 as a pure function of (S, k) on any worker
(a local cluster of `--jobs` processes or the workers of a `--scheduler`); the client alone writes
the campaign directory, from what the tasks return: `runs.jsonl` (one fsync'd line per finished
run: resumable, nothing counted twice), the regression scenarios and run directories of violating
runs, the ROS runs' directories, and at the end `campaign.json`. The report is the same, run for
run, whatever executed it.

Modules:
- `run`: the options a campaign's runs depend on, one run's spec, outcome and the run function;
- `ros`: a scenario through the ROS backend (on a worker) and its comparison with the in-process
  run (on the client);
- `regressions`: what the client keeps of a violating run;
- `journal`: runs.jsonl, its format and reader;
- `directory`: a new campaign directory, or one to resume, and what a resume may change;
- `cluster`: the Dask cluster the runs execute on (local, or a running scheduler);
- `engine`: the client's loop: submit, collect, journal, stop cleanly;
- `progress`: the progress line;
- `report`: totals, the table and campaign.json;
- `virtual_cluster`: a scheduler and workers on the project's virtual hosts (tests, bench).

What it may import: the core (`ltl_coord_core`), the CLI's launch code for ROS runs and virtual
hosts (`ltl_coord_cli.launch.hosts`, and `ltl-coord run` as a process), `ltl_coord_cli.errors`, Dask.
Never `ltl_coord_cli.commands`: the `campaign` verb parses arguments and prints, this package does
the work.
"""
