"""Stage 1, synthesis: kinematics, the link model, collision, the objective and the DoF search."""
