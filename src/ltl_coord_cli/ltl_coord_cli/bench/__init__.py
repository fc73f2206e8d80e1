"""Benchmark kinds of `ltl-coord bench` (one module per kind) and their shared helpers."""
