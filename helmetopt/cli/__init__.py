"""The ``helmetopt`` command line: one module per subcommand, each with ``register``."""

from .main import main

__all__ = ["main"]
