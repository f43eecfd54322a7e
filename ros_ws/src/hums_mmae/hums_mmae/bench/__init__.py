"""Benchmarks (`hums bench`, JSON): the core against filterpy, Monte-Carlo cells, the study, the ROS
pipeline in flight, and the machine probe only they use (stall_probe)."""
