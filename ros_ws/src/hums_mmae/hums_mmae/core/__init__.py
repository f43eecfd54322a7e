"""The estimator, ROS-free (numpy/scipy): the discrete hypothesis model, Riccati gains, the filter
bank (E6-E9), decisions (E10, E11), Monte Carlo, the statistical experiment (E12, E13), errors,
and the rotor -> bank builder (bank_setup). Equations: docs/method.md."""
