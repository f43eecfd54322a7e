# Once-per-revolution azimuth reference (tachometer pulse), topic /hums/tacho.
# Published when blade 1 passes over the tail (azimuth psi = 0), i.e. at phase 0 of a revolution.
# header.stamp: time of the pulse (int ns since the flight's t0 plus t0); header.frame_id: "rotor_shaft".
std_msgs/Header header
uint32 run                  # single-run index within the flight (0-based)
uint32 revolution           # revolution index within the single run (0 .. revs_per_run-1)
uint64 revolution_count     # revolutions since the start of the flight (0-based)
uint64 sample_index         # flight-wide index of the sample taken at this pulse (phase 0)
uint32 samples_per_rev      # N of the sampling (samples per revolution)
uint32 revs_per_run         # revolutions per single run (5 in the method)
float64 rotor_speed_rad_s   # Omega (rad/s) over the revolution that starts at this pulse
