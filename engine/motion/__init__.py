"""Stage 4, motion: IK, state validity, planning, timing and dynamics between the TSLs."""
