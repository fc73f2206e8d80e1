"""Simulation of the team: dynamics (eq. (1)), integration, sample-and-hold, monitors, the team
stepper and the in-process run."""
