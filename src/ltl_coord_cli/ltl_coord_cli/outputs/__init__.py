"""What a run writes and how it is read back, checked and shown.

`run_files` (the run directory's files, read and validated) and `run_output` (the run directory
written safely); `checker`, `checker_figures` and `check_result` (`ltl-coord check`); `plots`,
`animation` and `report` (the paper's figures, the animation, the self-contained report page);
`bag_info` and `message_dict` (a recorded bag and its messages as plain data); `rate_stats` (the
message rates of `topic hz`).

May import: the core and `errors`; never rclpy, `launch/` or `commands/`. So a run directory can be
checked and shown on a machine without ROS.
"""
