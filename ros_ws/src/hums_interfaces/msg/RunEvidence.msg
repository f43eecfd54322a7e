# Per-run evidence of the MMAE bank (docs/method.md 6.1, E19), topic /hums/mmae/run_evidence.
# Published once per single run, with the run's final decision (the last revolution, E10, E11).
# header.stamp: stamp of the run's last sample (the final decision's stamp); header.frame_id:
# "rotor_shaft". Arrays have one entry per hypothesis, in the order of hypothesis_names
# (entry 0 = baseline).
std_msgs/Header header
uint32 run                        # single-run index within the flight (0-based)
string[] hypothesis_names
float64[] log_likelihood_sums     # L_j = sum over the run's accepted samples of ln f_j (E8)
float64[] log_likelihood_ratios   # l_j = L_j - L_0 against the baseline (E19); l_0 = 0
uint32 samples_used               # samples of the run that updated the bank (in every sum)
uint32 samples_rejected           # samples of the run that were not used
int32 identified_index            # the run's final decision (E11); -1: flagged, not decided
string identified_name            # or "no_baseline_for_regime" (flagged run: sums NaN)
bool detected                     # identified model is not the baseline
