# MMAE decision over one completed revolution (E10, E11), topic /hums/mmae/decision.
# header.stamp: stamp of the last sample of the revolution; header.frame_id: "rotor_shaft".
std_msgs/Header header
uint32 run                       # single-run index within the flight (0-based)
uint32 revolution                # revolution index within the run (0 .. revs_per_run-1)
string[] hypothesis_names        # entry 0 = baseline (undamaged)
float64[] fitness                # q_j over this revolution (E10); sums to 1
int32 identified_index           # argmax_j q_j (E11)
string identified_name
bool detected                    # identified model is not the baseline
bool final                       # last revolution (t_d) of a single run: the single-run verdict
uint32 samples_used              # samples of the revolution that updated the bank
uint32 samples_rejected          # samples of the revolution that were rejected
