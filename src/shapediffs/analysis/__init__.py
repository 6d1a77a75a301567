"""Analyses of shape differences: shape space (7.1), exploration (7.2), analogies (7.3)."""
