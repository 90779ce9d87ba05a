"""The package's version: the one place it is written (``pyproject.toml`` reads it from here),
importable by every layer without importing the package's API."""

__version__ = "0.1.0"
