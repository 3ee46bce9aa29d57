"""Stage 4, motion: IK, state validity, planning, timing and dynamics between the TSLs."""


def preload() -> None:
    """Import TOPP-RA (:mod:`engine.motion.timing`'s, 0.4-1 s: it imports matplotlib.pyplot)
    now, before a pool forks: a worker would pay for it on its first timed path, which is
    the last check's critical path."""
    import toppra  # noqa: F401
