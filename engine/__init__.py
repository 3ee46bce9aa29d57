"""The engine: the task and catalog models and the pure design stages (see docs/architecture.md).

No FastAPI, SQLAlchemy or service import: it runs from a notebook, the CLI or the queue worker alike.
"""
