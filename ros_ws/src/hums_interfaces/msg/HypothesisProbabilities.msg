# MMAE hypothesis probabilities after one measurement sample (E6-E9), topic /hums/mmae/probabilities.
# header.stamp: stamp of the measurement sample this update used; header.frame_id: "rotor_shaft".
# All arrays have one entry per hypothesis, in the order of hypothesis_names (entry 0 = baseline).
std_msgs/Header header
uint32 run                        # single-run index within the flight (0-based)
uint32 revolution                 # revolution index within the run (0 .. revs_per_run-1)
uint32 sample                     # sample index within the run (0 .. revs_per_run*N-1)
uint32 phase                      # sample phase within the revolution (0 .. N-1), 0 = tacho pulse
string[] hypothesis_names
float64[] probabilities           # p_j(t_i) after the update (E9 with the p_min floor); sums to 1
float64[] log_likelihoods         # ln f_j(t_i) of this sample (E8), NaN when rejected
float64[] normalized_residuals    # sqrt(r_j^T A_j^-1 r_j / S) (E6, E7): ~1 for a consistent model
uint32 channels_used              # S: channels that entered the update (NaN channels are skipped)
bool rejected                     # true: the sample was not used, probabilities carried over
string reject_reason              # empty, or why: e.g. "nan_channel", "duplicate_stamp", "out_of_order"
