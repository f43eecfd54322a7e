"""The full study of method.md 5.4 (cases 1-7): Monte-Carlo cells as Dask tasks, cached, reported."""
