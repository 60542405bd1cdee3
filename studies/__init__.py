"""studies: the gait optimiser, the study runner, the reports and the CLI (uses multibody and cosim)."""
