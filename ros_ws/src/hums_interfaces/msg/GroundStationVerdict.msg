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
# The verdict mode (issue 30, docs/method.md 6.1-6.3): sequential (Wald per fault, E20),
# identity (N-of-n_D per fault) or n_of_nd (the fields above). In the first two,
# n_runs_required is the run budget, detections the runs that named a fault, and:
string verdict_mode              # "sequential", "identity" or "n_of_nd"
string fault_name                # the fault named ("" while pending or healthy)
uint32 runs_used                 # runs the verdict used (== runs_counted while pending)
float64 alpha                    # design false-verdict rate (sequential / identity)
float64 beta                     # design missed-fault rate (sequential / identity)
uint32 n_of_nd_runs_required     # what the paper's N-of-n_D test needs at alpha / beta (0: none)
uint32 n_of_nd_threshold         # its n_D
string verdict_text              # the verdict in words, as printed
