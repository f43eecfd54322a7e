# Ground-station statistical experiment (E12, E13), topic /hums/ground_station/verdict.
# N single runs are counted; the decision is "damage" (H1) when detections >= n_D.
# header.stamp: time of the last counted run's final decision; header.frame_id: "ground_station".
uint8 DECISION_PENDING=0         # fewer than N runs and the outcome is not yet fixed
uint8 DECISION_NO_DAMAGE=1       # H0
uint8 DECISION_DAMAGE=2          # H1
std_msgs/Header header
uint32 n_runs_required           # N
uint32 n_detect_threshold        # n_D
uint32 runs_counted              # single runs counted so far (0 .. N)
uint32 detections                # counted runs whose final decision detected damage
uint8 decision                   # one of DECISION_*
string decision_name             # "pending", "no_damage" or "damage"
bool complete                    # N runs counted (or the outcome cannot change any more)
float64 design_p_fa              # P_FA of the (N, n_D) design (E12)
float64 design_p_d               # P_D of the (N, n_D) design (E13)
float64 single_run_p_fa          # single-run p_FA the design used
float64 single_run_p_d           # single-run p_D the design used
string calibration_source        # calibration file, or "parameters" when given directly
string last_identified_name      # identified model of the last counted run
