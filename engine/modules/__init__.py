"""Stage 2, modules: the catalog, the DH-to-module mapping, the as-built arm, H/L combinations, the mass model."""
