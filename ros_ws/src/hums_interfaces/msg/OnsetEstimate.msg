# The onset of a fault within a single run (issue 32): the MMAE node's change statistic on the
# per-revolution log-likelihood ratios of the run (core/onset.py, a CUSUM per hypothesis against
# the baseline) raised an alarm. Topic /hums/mmae/onset (transient-local). Published with the
# decision of the alarm's revolution (final false) and again with the run's final decision,
# before its RunEvidence (final true, with the evidence from the onset on): a run whose fault
# began mid-run is counted by the ground station as damaged from the onset, not as a mixed run.
# header.stamp: the stamp of the decision it is published with; header.frame_id: "rotor_shaft".
std_msgs/Header header
uint32 run                        # single-run index within the flight (0-based)
bool final                        # published with the run's final decision
string hypothesis                 # the hypothesis whose statistic crossed the threshold
uint32 onset_revolution           # estimated first revolution of the fault, within the run
builtin_interfaces/Time onset_stamp   # stamp of that revolution's first sample
uint32 alarm_revolution           # the revolution at which the statistic crossed the threshold
builtin_interfaces/Time alarm_stamp   # stamp of that revolution's first sample
float64 statistic                 # the statistic at the alarm
float64 threshold                 # the alarm threshold
string[] hypothesis_names         # entry 0 = baseline (final only)
float64[] log_likelihood_ratios   # final only: l_j summed over the run's accepted samples from
                                  # the onset revolution to the run's end (E19 from the onset)
uint32 samples_used               # final only: the samples in those sums
