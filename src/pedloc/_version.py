"""pedloc's version, defined here alone (pyproject.toml reads it: ``dynamic = ["version"]``)."""

__version__ = "0.1.0"
