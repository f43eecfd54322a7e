"""The full study of docs/method.md section 8 (cases 1-7): Monte-Carlo cells as Dask tasks, cached, reported."""
