"""What an operator runs: fly (through the launch script), the launcher, recorder, replay, monitor,
analyze, bag I/O, and the command-line options of these tools."""
