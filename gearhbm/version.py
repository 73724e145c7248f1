"""The package version (its own module, so any module can read it without importing the root)."""
__version__ = "0.1.0"
