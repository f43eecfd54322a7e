# Hingeless two-bladed rotor with elastic blades on a fixed shaft: the crack-study truth model
# (the source's section 5.3 and study case 5: docs/elastic.md). SI units (m, kg, s, rad, N).
# "given" = the spec; every other value is a documented choice (see docs/elastic.md).
# Edit a copy and pass its path to hums_truth.elastic.ElasticParams.load(path); values are
# validated at load time.
rotor:
  blades: 2
  radius: 7.1                    # R [m], given
  chord: 0.76                    # c [m], given
  twist: -0.15708                # linear twist tip-minus-root [rad] (-9 deg), as the rigid rotor;
                                 #   zero at 0.75 R, so the collective is theta_0.75
  rotor_speed: 34.0              # Omega [rad/s], given
  root_offset: 0.0               # radius of the blade clamp [m]. 0 = the uniform blade cantilevered
                                 #   on the shaft axis (Bramwell, Helicopter Dynamics, 2nd ed. 2001,
                                 #   ch. 9, the textbook hingeless blade): the closed-form cantilever
                                 #   and the textbook Southwell coefficients apply with L = R
  root_cutout: 1.0               # start of the lifting span [m] (r/R = 0.14), as the rigid rotor
structure:
  mass_per_length: 20.0          # m [kg/m], given, uniform root to tip
  ei_flap: 7.6e+4                # EI out of plane [N m^2], given
  ei_chord: 1.2e+6               # EI in plane [N m^2], given
  gj: 8.6e+4                     # torsional stiffness [N m^2], given
  # Section mass radii of gyration about the elastic axis (= the quarter chord, where the centre
  # of mass and the aerodynamic centre also lie: no chordwise offsets, a mass-balanced blade).
  # k_chordwise^2 + k_flapwise^2 = I_p / m; I_p = 0.446 kg m (the rigid rotor's 3.0 kg m^2 pitch
  # inertia spread over its blade). The difference gives the propeller moment
  # (k_chordwise^2 - k_flapwise^2) m Omega^2 sin(theta) cos(theta) (Johnson, Helicopter Theory 9.4).
  radius_of_gyration_chordwise: 0.148   # [m] (0.195 c)
  radius_of_gyration_flapwise: 0.02     # [m] (thin section)
  # Kelvin-Voigt structural damping: stress = E (strain + mu * strain rate), i.e. a damping matrix
  # mu * K_elastic(pitch); a crack reduces it with the stiffness. mu = 1.5e-3 s gives ~1 % of
  # critical damping on the first lag mode (0.66/rev) in vacuum, the typical structural damping
  # of a composite blade (Johnson, Rotorcraft Aeromechanics 2013, 16.6). There is no lag damper.
  structural_damping: 1.5e-3     # mu [s]
  # Section data of the physical crack (crack.crack_definition: depth; elastic/fracture.py):
  # the thickness h of the section in which an edge crack of depth a grows (a/h = depth_ratio),
  # 12 % of the chord (a NACA 0012 section), and Poisson's ratio (aluminium alloy spar; a
  # glass/epoxy laminate is 0.25-0.3). The chord enters no compliance (it cancels).
  section_thickness: 0.0912      # h [m] = 0.12 c
  poisson_ratio: 0.3             # nu
mesh:
  # 21 equal beam elements (0.338 m = 0.0476 R): every crack location of the spec (x/R = 0.1 ..
  # 0.9 and the filters' 0.15, 0.35, 0.55, 0.75) lies strictly inside its own element, at least
  # 0.1 element lengths from a boundary (20 elements of 0.05 R would put them on the nodes).
  elements: 21
  gauss_points: 4                # per element (exact for the mass, stiffness and centrifugal terms)
  aero_sections: 16              # Gauss-Legendre blade-element sections, cutout to tip
modes:
  # Rotating vacuum modes of each blade (its own stiffness, crack included) at the reference
  # collective, coupled flap/lag/torsion through the pitch and twist; sorted by frequency.
  filter: 6                      # per blade in the filters: lag 1, flap 1-3, torsion 1, lag 2
                                 #   (0.66 .. 4.9/rev); tests/elastic: they capture the hub loads
  truth: 16                      # per blade in the truth (up to 24/rev: flap 1-8, lag 1-4, torsion 1-4)
  reference_collective: 0.14     # theta_0.75 of the modal basis [rad] (near the trimmed 9.8 deg)
  # Structural equations of the truth: 'exact' = the bending stiffness rotated to the exact total
  # pitch (control + twist + elastic twist) at the Gauss points; 'second_order' = expanded to
  # second order in the deflections (the Hodges-Dowell ordering, the filters' form). The two
  # trimmed hub loads differ by 23 N rms (the root curvature makes (EI_c - EI_f) w''^2 phi^2
  # comparable to the torsion stiffness); their crack signatures by 1 %.
  truth_structure: exact
aerodynamics:                    # the rigid rotor's (data/articulated.yaml, docs/rotor.md)
  air_density: 1.225             # [kg/m^3], ISA sea level
  lift_curve_slope: 5.73         # a [1/rad] (Johnson, Helicopter Theory 5.2)
  profile_drag: 0.010            # c_d0 (Prouty, Helicopter Performance, ch. 1)
  inflow: drees                  # Glauert momentum + Drees linear variation, frozen at trim
  pitch_aero_damping: true       # quasi-steady pitch damping about c/4 (Theodorsen, a = -1/2)
flight:                          # the rigid rotor's flight condition and trim targets
  advance_ratio: 0.3             # mu, given
  fuselage_mass: 3900.0          # [kg]: mean hub force normal to the flight path = its weight
  fuselage_flat_plate_area: 1.86 # f [m^2]: mean hub force along the path = 0.5 rho V^2 f
  gravity: 9.80665               # [m/s^2]
process_noise:
  # Unmodelled distributed loads (turbulence), uniform over the lifting span of each blade,
  # zero mean, held over each sample, independent sample to sample. Standard deviations:
  flap_load: 15.0                # [N/m] out of plane (0.5 % of the mean lift per metre)
  lag_load: 8.0                  # [N/m] in plane
  torsion_load: 1.0              # [N m/m] about the elastic axis
crack:
  # 'element_fraction' (the source's, study case 5): all three stiffnesses of the element
  # containing the crack x (1 - reduction); its size scales with the element length (on the
  # 21-element mesh, 5 % equals a physical crack of a/h 0.14 in flap, 0.21 in chord and 0.20 in
  # torsion: docs/elastic.md). 'depth': an open edge crack of depth ratio a/h, the same physical
  # crack on any mesh (elastic/fracture.py).
  crack_definition: element_fraction
  reduction: 0.05                # all three stiffnesses of the cracked element, given (5 %)
  depth_ratio: 0.2               # a/h of the 'depth' crack, in (0, 0.6]
  blade: 1                       # the cracked blade (1 or 2)
  filter_locations: [0.15, 0.35, 0.55, 0.75]           # x/R of the filter hypotheses, given
  truth_locations: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]   # true damage, given
