"""The `ltl-coord` command-line interface."""
