"""The version of nicert (one place; the package and the results files read it here)."""

__version__ = "0.1.0"
