"""Benchmark kinds of `ltl-coord bench` (one module per kind) and their shared helpers.

May import: the core, `campaign/`, `launch/`, `outputs/`, `errors` and the ROS packages; never
`commands/`.
"""
