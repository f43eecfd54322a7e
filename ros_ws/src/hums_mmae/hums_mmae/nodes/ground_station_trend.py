"""The ground station's severity trend and maintenance advisory (issue 31 item 3; docs/method.md
4.3, E21, E24-E26), rclpy-free: the node, its tests and `hums analyze` use it on the store's rows.

Per aircraft (the store's experiment key) and fault, the runs' severity estimates (SeverityRow:
each run's log-likelihood profile on its sub-bank's grid, E21) are grouped by flight (the MMAE
node's flight_id); a flight's estimate sums its runs' profiles (E21 over the flight, as the
Monte-Carlo campaign does, study/campaign.py; or, with trend_flight_combination huber, E49's
robust combination, core/trend.py combine_flight_runs) and takes the posterior's median and sd
(E22, E23). The flights' estimates at their flight hours feed core/trend.py's level-and-slope tracker
(E24, E25; by default its hinge over an estimated onset, E32-E33, parameter trend_model) against
the fault's limit (E26).

Flight hours of a flight: the airframe hours the aircraft reported (the MMAE node's parameter
flight_hours, carried by every SeverityEstimate as the hours at the run's end; the flight's
latest run counts); a flight that reported none is put at the previous flight's hours plus its
own recorded duration (its latest run's end after its first sample: the stamps' time). So a
fleet's real flights need no setting beyond the hour meter, and simulated flights (seconds
long) are spread in hours only when the hours are given (`hums fly --flight-hours H`).

Limits are the ground station's parameters, in the maintainer's units (a loss or an increase
in %, the friction factor), changed here into the core's changes c (core/severity.py).
"""

from __future__ import annotations

import dataclasses

from hums_mmae.core import severity as sv
from hums_mmae.core import trend as tr

# fault -> the ground-station parameter of its limit (ground_station_params.py)
LIMIT_PARAMS = {"pitch_link": "limit_pitch_link", "lag_damper": "limit_lag_damper",
                "pitch_bearing": "limit_pitch_bearing", "moisture": "limit_moisture"}
SD_FLOOR = tr.SD_FLOOR   # of the limit: an sd of 0 (a profile of one point) is not a weight


def limit_change(fault: str, value: float) -> float:
    """A limit in the maintainer's unit (sv.quantity: % or the factor) -> its change c."""
    return float(value) - 1.0 if sv.kind(fault) == "multiply" else float(value) / 100.0


def limits_from_params(p) -> dict:
    """{fault: limit change} of the ground station's limit parameters."""
    return {fault: limit_change(fault, p[name]) for fault, name in LIMIT_PARAMS.items()}


def settings_from_params(p) -> tr.TrendSettings:
    taus = [float(t) for t in p["trend_growth_time_constants_h"]]
    return tr.TrendSettings(horizon_h=float(p["trend_horizon_h"]),
                            growth_probability=float(p["trend_growth_probability"]),
                            min_flights=int(p["trend_min_flights"]),
                            model=str(p["trend_model"]),
                            onset_rate_per_h=float(p["trend_onset_rate_per_h"]),
                            measurement=str(p["trend_measurement"]),
                            flight_sd=str(p["trend_flight_sd"]),        # E45 or E23's
                            flight_sd_scales=tuple(
                                (fault, float(v)) for fault, v in
                                zip(LIMIT_PARAMS, p["trend_flight_sd_scales"])
                                if float(v) != 1.0),
                            # [0.0]: no exponential law, the hinge's straight line only (E39)
                            growth_time_constants_h=() if taus == [0.0] else tuple(taus),
                            exponential_probability=float(p["trend_exponential_probability"]),
                            # E21's sum of a flight's runs or E49's robust combination
                            flight_combination=str(p["trend_flight_combination"]),
                            huber_threshold=float(p["trend_huber_threshold"]))


@dataclasses.dataclass
class FlightEstimate:
    """One flight's severity of one fault: its runs' profiles combined (E21's sum, or E49),
    E22-E23."""
    flight_id: str
    hours: float
    first_stamp_ns: int
    last_stamp_ns: int
    runs: int
    estimate: sv.SeverityEstimate
    identified_runs: int = 0     # runs whose final decision named this fault
    profile: tuple = ()          # the flight's profile (its runs combined: E21 or E49) on ...
    grid: tuple = ()             # ... its grid: the trend's measurement is taken from it (E38)
    down_weighted: int = 0       # runs E49 tempered (0 with E21's sum)


def flights_of(rows, fault: str, settings: tr.TrendSettings | None = None) -> list:
    """The flights' estimates of ``fault`` (FlightEstimate), in flight order, from the store's
    SeverityRows, each flight's runs combined by settings.flight_combination (E21's sum or
    E49, tr.combine_flight_runs); a run whose grid is not its flight's first run's is left out
    (another bank: its profile cannot be combined with the others); default settings: the
    trend's (TrendSettings())."""
    settings = tr.TrendSettings() if settings is None else settings
    flights: dict = {}
    for r in sorted((r for r in rows if r.fault == fault), key=lambda r: (r.stamp_ns, r.run)):
        flights.setdefault(r.flight_id, []).append(r)
    out, previous_hours = [], 0.0
    for flight_id, runs in sorted(flights.items(), key=lambda kv: kv[1][0].stamp_ns):
        grid = runs[0].grid_changes
        same = [r for r in runs if r.grid_changes == grid]
        combined, down = tr.combine_flight_runs(
            [[r.log_likelihood_profile for r in same]], grid, settings)
        profile = combined[0]
        known = [r.flight_hours for r in same if r.flight_hours is not None]
        if known:
            hours = max(known)
        else:   # the previous flight's hours + this flight's recorded time
            hours = previous_hours + max(r.flight_elapsed_s for r in same) / 3600.0
        previous_hours = hours
        est = sv.estimate(fault, profile, grid)[0]
        out.append(FlightEstimate(flight_id, float(hours), same[0].stamp_ns, same[-1].stamp_ns,
                                  len(same), est, sum(r.identified for r in same),
                                  tuple(float(v) for v in profile), tuple(grid), down[0]))
    return out


def advisory_raised(flights, states) -> bool:
    """The trend's advisory (E26) counts for a fault the bank names: its latest flight's runs
    identified it in at least half of them. A severity sub-bank explains any fault's data as
    best it can (4.2: the estimate is conditional on the fault), so with every fault estimated
    (severity_estimates 'all') a growing pitch link also grows the pitch bearing's estimate
    (measured: x4.5 and rising at 50 h, tests/ros/test_gs_trend.py); only the named fault's
    trend raises the advisory, every fault's is kept and shown."""
    return bool(states[-1].advisory and 2 * flights[-1].identified_runs >= flights[-1].runs)


def track(rows, limits: dict, settings: tr.TrendSettings) -> dict:
    """{fault: (flights, states)} for every fault of the rows that has a limit: the flights'
    estimates and the trend's state after each (core/trend.py TrendState, E24-E26), in flight
    hours order."""
    out = {}
    for fault in sorted({r.fault for r in rows}):
        if fault not in limits:
            continue
        flights = sorted(flights_of(rows, fault, settings), key=lambda f: (f.hours, f.first_stamp_ns))
        if not flights:
            continue
        # the trend's measurement per flight from its profile (E38 by default), as the
        # Monte-Carlo campaign takes it (core/trend.py trend_measurements); a flight's own
        # grid (flights of other banks may differ)
        measured, sds = [], []
        for f in flights:
            m, s = tr.trend_measurements(fault, [f.profile], f.grid, limits[fault], settings)
            measured.append(m[0])
            sds.append(s[0])
        states = tr.track(fault, limits[fault], [f.hours for f in flights], measured, sds,
                          settings)
        out[fault] = (flights, states)
    return out


def advisory_fields(state: tr.TrendState) -> dict:
    """The MaintenanceAdvisory fields of a trend state, in the maintainer's units."""
    q = sv.quantity(state.fault)
    scale = 100.0 if q["unit"] == "%" else 1.0
    return {"fault": state.fault, "quantity": q["quantity"], "unit": q["unit"],
            "flights": int(state.flights), "flight_hours": float(state.hours),
            "severity": float(sv.physical(state.fault, state.level)),
            "severity_pm": float(tr.Z90 * state.level_sd * scale),
            "rate_per_10h": float(state.rate * 10.0 * scale),
            "rate_per_10h_sd": float(state.rate_sd * 10.0 * scale),
            "limit": float(sv.physical(state.fault, state.limit)),
            "hours_to_limit": float(state.time_to_limit_h),
            "hours_to_limit_lower": float(state.time_to_limit_low_h),
            "hours_to_limit_upper": float(state.time_to_limit_high_h),
            "p_growing": float(state.p_growing),
            "advisory_flight_hours": (float(state.advisory_hours)
                                      if state.advisory_hours is not None else float("nan")),
            "text": state.text()}
