"""Continuous control layer: barriers, per-agent control law (eq. (3)), adaptation (eq. (4)),
hybrid switching."""
