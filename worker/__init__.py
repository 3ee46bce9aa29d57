"""modsynth's design engine (pure stages) and its command line, queue worker and server."""

__version__ = "0.1.0"  # the one place the version is set (pyproject.toml reads it)
