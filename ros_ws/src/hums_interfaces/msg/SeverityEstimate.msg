# Severity of a fault in one single run with its 90 % interval (docs/method.md 4.2, E21-E23),
# topic /hums/mmae/severity (transient-local, like the run evidence). Published by the MMAE node
# after a run's final decision (E11): for the identified fault (severity_estimates "identified"),
# or for every fault of the bank ("all": the trend's input for every fault, E24-E26), never for
# a run decided healthy in "identified". The fault's severity sub-bank (core/severity.py) runs on
# the run's own samples, as `hums analyze --severity` does offline.
# header.stamp: the run's final decision's stamp; header.frame_id: "rotor_shaft".
std_msgs/Header header
uint32 run                        # single-run index within the flight (0-based)
string aircraft                   # tail number (the MMAE node's parameter aircraft; "" unnamed)
string flight_id                  # this flight's identity (a UUID per MMAE node start)
float64 flight_hours              # airframe hours at the run's end: parameter flight_hours + the
                                  # flight's elapsed stamp time; NaN: flight_hours not given
                                  # (the ground station then counts recorded flight time)
float64 flight_elapsed_s          # the run's end, seconds after the flight's first sample
string fault                      # the fault estimated (hums_truth FAULTS name)
bool identified                   # the run's final decision named this fault
string parameter                  # the blade parameter it changes, e.g. pitch_link_stiffness
string quantity                   # e.g. "pitch link stiffness loss", "pitch damping factor"
string unit                       # "%" (a loss or increase) or "x" (a factor)
float64 estimate                  # posterior median (E23), in unit
float64 lower                     # the interval's lower quantile (E23), in unit
float64 upper                     # its upper quantile, in unit
float64 level                     # the interval's probability (0.9)
float64 change                    # the same median as a change c (core/severity.py: 0 = undamaged)
float64 change_lower
float64 change_upper
float64 change_sd                 # the posterior's standard deviation, in change
bool at_bound                     # the profile's maximum at the grid's top: may lie above it
float64[] grid_changes            # the sub-bank's grid of changes (E21), from 0
float64[] log_likelihood_profile  # each grid filter's summed ln f over the samples used (E21)
uint32 first_sample               # the samples used start here (0: the whole run; > 0: from
                                  # the fault's estimated onset within the run, issue 32)
uint32 samples_used               # samples of the run in the profile
bool flagged                      # not estimated (numbers NaN, arrays empty): reason says why
string reason                     # "" or why not estimated (e.g. no_baseline_for_regime)
string text                       # the estimate in words, e.g. "pitch_link: pitch link ..."
