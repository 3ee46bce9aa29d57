"""Stage 3, export: URDF, SRDF, BOM, MoveIt package, trajectories, and the viewer and plots of a design."""
