"""Continuous control layer: barriers, per-agent control law (eq. (4)), adaptation (eq. (5)), hybrid switching."""
