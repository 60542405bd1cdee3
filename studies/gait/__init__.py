"""Gait optimisation: spline trajectories, phases, constraints, criteria and the multi-start optimiser."""
