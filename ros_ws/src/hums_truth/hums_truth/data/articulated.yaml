# Rigid articulated two-bladed rotor on a rigid fuselage: the truth model's parameters.
# SI units throughout (m, kg, s, rad, N). "given" = the source's rotor data (its Table 5.1; docs/rotor.md "Model");
# every other value is a documented choice, with its reference, representative of a
# 4.3 t two-bladed utility helicopter (UH-1H class: R = 7.3 m, Omega = 33.9 rad/s).
# Edit a copy and pass it with --params; every value is validated at load time.
rotor:
  blades: 2
  radius: 7.1                    # R [m], given
  chord: 0.76                    # c [m], given
  twist: -0.15708                # linear twist tip-minus-root [rad] (-9 deg), given; zero at 0.75 R
  rotor_speed: 34.0              # Omega [rad/s], given
  mass_per_length: 20.0          # blade mass per unit span, hinge to tip [kg/m], given
  hinge_offset: 0.35             # flap and lag hinge offset e [m] (e/R = 0.049; Johnson,
                                 #   Helicopter Theory 9.3: 0.03-0.06 for articulated rotors);
                                 #   gives a rotating flap frequency of 1.04/rev, lag 0.28/rev
  root_cutout: 1.0               # start of the lifting span [m] (r/R = 0.14)
  pitch_inertia: 3.0             # blade inertia about the feathering axis [kg m^2]
                                 #   (chordwise mass of a 142 kg, 0.76 m chord blade)
  pitch_horn_arm: 0.25           # pitch-horn arm [m]; torsional stiffness = k_link * arm^2
  pitch_link_stiffness: 1.0e6    # [N/m], given
  lag_damping: 3000.0            # lead-lag damper [N m s/rad], given
  pitch_damping: 10.0            # pitch-bearing damping [N m s/rad], given
  pitch_damper_rate: total       # the rate the pitch-bearing damper resists: total (the bearing's
                                 #   rotation, swashplate command + elastic: physical, default) |
                                 #   elastic (the pitch-link deflection only). Decides study case 4:
                                 #   the 1/rev cyclic command rate (~2.8 rad/s) is ~10x the elastic one
aerodynamics:
  air_density: 1.225             # [kg/m^3], ISA sea level
  lift_curve_slope: 5.73         # a [1/rad], NACA 0012 class (Johnson, Helicopter Theory 5.2)
  profile_drag: 0.010            # c_d0, constant (Prouty, Helicopter Performance, ch. 1)
  inflow: drees                  # uniform | drees (Glauert momentum + Drees linear variation,
                                 #   Johnson, Helicopter Theory 4.1.7); frozen at trim
  pitch_aero_damping: true       # quasi-steady thin-airfoil pitch damping about c/4:
                                 #   M = -(pi/8) rho c^3 U theta_dot (Theodorsen, a = -1/2)
flight:
  advance_ratio: 0.3             # mu, given
  fuselage_mass: 3900.0          # [kg] (gross 4.2 t minus blades); the trim thrust target
  fuselage_flat_plate_area: 1.86 # equivalent drag area f [m^2] (UH-1H ~20 ft^2, Prouty)
  gravity: 9.80665               # [m/s^2]
fuselage:
  # Rigid fuselage, body axes x forward, y left, z up, origin at its centre of gravity.
  inertia: [5000.0, 18000.0, 15000.0]   # Ixx, Iyy, Izz [kg m^2] (UH-1H class, Heffley NASA CR-3144)
  hub_position: [0.0, 0.0, 1.9]         # hub centre relative to the CG [m]
  # The airframe "hold": pilot / stability-augmentation restoring loads, a spring and a damper
  # per rigid-body degree of freedom (natural frequency, damping ratio), keeping the trimmed
  # attitude and flight path under process noise. It must not damp the rotor's in-plane (lag)
  # modes: collective lag + yaw at 0.32/rev = 1.7 Hz, differential lag at 0.48/rev = 2.6 Hz
  # (hums model check, floquet_modes). So the position and heading loops (x, y, z, yaw) are
  # low-bandwidth, 0.1 Hz (17x below the collective lag mode: yaw damping 13 kN m s instead
  # of 66 kN m s at 0.5 Hz), and only the attitude loop (roll, pitch) sits at 0.5 Hz, as a
  # stability augmentation: without it the coupled heave-pitch flight-dynamics mode (thrust tilt
  # with attitude) diverges (Floquet |mult| 1.12 with every loop at 0.1 Hz). docs/rotor.md.
  hold_frequency: 0.5            # attitude loop, roll and pitch [Hz]
  hold_frequency_position: 0.1   # position and heading loop, x, y, z and yaw [Hz]
  hold_damping_ratio: 0.7        # every loop
process_noise:
  # Unmodelled loads (turbulence, wake): zero-mean, held over each sample, independent
  # sample to sample (a band-limited white sequence). Standard deviations:
  flap_moment: 300.0             # per blade, about the flap hinge [N m]
  lag_moment: 150.0              # per blade, about the lag hinge [N m]
  pitch_moment: 5.0              # per blade, about the feathering axis [N m]
  fuselage_force: 200.0          # each body axis [N]
  fuselage_moment: 200.0         # each body axis [N m]
truth_fidelity:
  # Effects that make the TRUTH differ from the filters' model (hums_truth/fidelity.py,
  # rigid/realistic.py; docs/rotor.md "Truth fidelity"). The filters never read this section.
  # `enabled` flags: all false here (the ideal truth, bit for bit the matched model); `--truth
  # realistic` turns all on, `--truth EFFECT[,EFFECT]` some. Magnitudes are half-widths of
  # uniform draws unless stated; each is validated against its documented range.
  dynamic_inflow:
    # Pitt-Peters 3-state dynamic inflow (Pitt & Peters, Vertica 5, 1981; Peters & HaQuang,
    # JAHS 33(4), 1988) perturbing the trim's Glauert/Drees inflow, driven by the hub thrust and
    # roll/pitch moments' departure from their trim means. The filters keep the frozen Drees inflow.
    enabled: false
    load_gain: 1.0               # scale on the driving loads [-] (1 = the theory), range 0..2
  tolerances:
    # As-built blade-to-blade differences, drawn once per aircraft seed, per blade.
    enabled: false
    mass: 0.0025                 # mass and spanwise static moment after balancing (+-0.25 %;
                                 #   engineering estimate of a matched blade set)
    track_tip_mm: 3.0            # tip track from pitch-link length / tab [mm] (about 1/8 in, a
                                 #   typical track adjustment tolerance; engineering estimate)
    pitch_link_stiffness: 0.05   # +-5 % (engineering estimate: rod-end and bearing tolerances)
    lag_damping: 0.10            # +-10 % (acceptance tolerance of elastomeric dampers, estimate)
    pitch_damping: 0.20          # +-20 % (bearing friction scatter, estimate)
  damper_temperature:
    # Elastomeric lag-damper damping falls as it warms: tens of percent over the operating
    # temperature range. Engineering estimate used: -0.7 %/degC, the damper temperature drawn
    # per run (an independent flight) within +-20 degC of the design point: +-14 % damping.
    enabled: false
    temperature_range_c: 20.0    # [degC]
    damping_per_degree: 0.007    # relative damping change per degC [-]
  rotor_speed:
    # Governor: a steady droop per flight (trimmed) plus an oscillation; ~+-1 % together
    # (engineering estimate). Samples stay phase-locked to the tacho (N per revolution), so the
    # sample and tacho times follow Omega(t); the shaft's angular acceleration loads the lag hinges.
    enabled: false
    droop: 0.005                 # +-0.5 % per flight condition [-]
    oscillation: 0.005           # amplitude, relative [-]
    oscillation_hz: 0.5          # governor / engine oscillation frequency [Hz] (estimate)
  turbulence:
    # Dryden vertical gust at the disk, MIL-F-8785C 3.7.3 / MIL-HDBK-1797 low altitude:
    # sigma_w = 0.1 W20, L_w = h; frozen field: its fore-aft gradient across the disk too. In
    # addition to the white held loads of process_noise.
    enabled: false
    w20_knots: 15.0              # wind speed at 20 ft: 15 kt = light turbulence (8785C fig. 10)
    altitude_ft: 100.0           # [ft]
  sensors:
    # Installed-sensor errors: scale factor and bias per channel drawn per aircraft; outliers
    # and sample-time jitter per sample.
    enabled: false
    scale_tip: 0.01              # +-1 % (optical tip sensors, estimate)
    scale_hub: 0.035             # +-3.5 % (strain-gauge hub loads: 2-5 % calibration, estimate)
    scale_accel: 0.015           # +-1.5 % (accelerometers: 1-2 % sensitivity tolerance)
    bias_sigmas: 0.5             # bias +-0.5 noise sigma per channel (residual offset, estimate)
    outlier_probability: 0.001   # per sample and channel: the noise drawn 10x wider
    outlier_sigmas: 10.0         # heavy tail: the outliers' sigma in units of the noise sigma
    jitter_s: 5.0e-6             # rms sample-time jitter [s] (0.3 % of the 1.44 ms interval)
  flight_condition:
    # Off the filters' design point: `flights` flight conditions per aircraft, each trimmed
    # (pilot retrims); runs are assigned to them in turn.
    enabled: false
    gross_weight: 0.03           # +-3 % fuselage mass [-]
    advance_ratio: 0.03          # +-3 % of mu [-]
    flights: 3                   # flight conditions per aircraft (each costs a trim once)
  severity_spread:
    # Damaged truths drawn continuously around the bank's severity: the fault's parameter change
    # (factor - 1) times 1 + spread * U(-1, 1), per run (level 3 of the pitch link, -20 %:
    # -15..-25 %, between bank levels 2 and 4).
    enabled: false
    spread: 0.25
