# Maintenance advisory of one aircraft and fault (docs/method.md 4.3, E24-E26), topic
# /hums/ground_station/advisory (transient-local). The ground station tracks, per aircraft and
# fault, the per-flight severity estimates (the flights' SeverityEstimate profiles summed, E21)
# against flight hours with a level-and-slope Kalman tracker (E24, E25) and publishes this once
# the advisory is raised (the fault growing beyond doubt and the median time to the fault's
# limit within the horizon, E26), and again after every later flight of that fault (the
# prediction updated). Nothing is published for a fault that raises no advisory: a healthy
# aircraft publishes none.
# header.stamp: the latest flight's latest severity stamp; header.frame_id: "ground_station".
std_msgs/Header header
string aircraft                   # tail number ("" unnamed)
string fault
string quantity                   # e.g. "pitch link stiffness loss"
string unit                       # "%" or "x"
uint32 flights                    # flights tracked
float64 flight_hours              # flight hours of the latest flight tracked
float64 severity                  # the trend's current level, in unit
float64 severity_pm               # its 90 % half-width, in unit
float64 rate_per_10h              # the trend's rate, unit per 10 flight hours
float64 rate_per_10h_sd
float64 limit                     # the fault's limit (ground-station parameter), in unit
float64 hours_to_limit            # median predicted flight hours to the limit (E26); inf: never
float64 hours_to_limit_lower      # its 5 % quantile
float64 hours_to_limit_upper      # its 95 % quantile (inf: beyond any horizon)
float64 p_growing                 # P(rate > 0)
float64 advisory_flight_hours     # flight hours at which the advisory was first raised
string text                       # the report's line, e.g. "pitch_link: pitch link stiffness
                                  # loss 12.0 % +- 3 %, growing +1.5 % per 10 h; reaches the
                                  # 30.0 % limit in 120 h (80-170 h)"
