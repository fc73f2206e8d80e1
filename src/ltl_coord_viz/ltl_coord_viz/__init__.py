"""ltl-coord live view (Foxglove bridge node)."""
