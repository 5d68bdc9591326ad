"""Version of hstraj."""

__version__ = "0.1.0"
