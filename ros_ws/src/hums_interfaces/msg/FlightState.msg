# The flight state a HUMS measures for one single run (hums_truth/flight_state.py): what selects
# the run's calibrated baseline, its flight regime (hums_mmae core/regimes.py). Topic
# /hums/flight_state, transient-local; published once per run, just before the run's first tacho
# pulse and sample. header.stamp: that first sample's stamp (int ns since the flight's t0 plus
# t0, like every topic); header.frame_id: "aircraft".
std_msgs/Header header
uint32 run                       # single-run index within the flight (0-based), as on the tacho
float64 indicated_airspeed_kt    # indicated airspeed [kt] as measured (air-data error included); NaN: not measured
float64 gross_weight_kg          # gross-weight estimate [kg] as measured; NaN: not measured
bool valid                       # both values measured (finite)
