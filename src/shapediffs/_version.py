"""The package version (read by the root package, the eigenpair cache and the store)."""

__version__ = "0.1.0"
