"""MMAE filter bank, decisions, Monte Carlo, statistical experiment; MMAE and ground-station nodes."""
