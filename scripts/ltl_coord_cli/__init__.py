"""The `scripts/ltl-coord` command-line interface (runs inside the set-up environment)."""
