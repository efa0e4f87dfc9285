# Reference plant of ladle_twin_ros: a hot-metal charging crane pouring a ~330 t ladle.
# Sources: Popov & Griffiths 2024 (Table 1 joints, Table 2 ladle, Sect. 4-5 charge and c).
# Values the paper does not give are ASSUMED (DESIGN.md section 4) and listed under `assumed:`;
# replace them with the site's drawings before trusting absolute numbers.
# SI units throughout (m, kg, s, Pa, rad) unless a key says otherwise (_deg, _rpm, _mm).

assumed:
  - ladle.interior
  - ladle.lip_radius
  - ladle.trunnion_height
  - ladle.empty_com_height
  - crane.main_hook_mass
  - crane.aux_hook_mass
  - crane.drum_diameter
  - crane.reeving
  - crane.geometry
  - crane.limits

physics:
  gravity: 9.8            # m/s^2, Table 2
  hm_density: 6900.0      # kg/m^3, Table 2

charge:
  hm_mass: 331500.0                    # kg, Sect. 4.2
  flow_resistance_coefficient: 0.32    # c, Sect. 5.1 (mean of Table 3)

# The charge lifecycle (ladle_twin_ros/core/charges.py): when a ladle is on the hooks, upright,
# pouring, or a new one. Optional; these are the defaults.
charges:
  ladle_present: 0.5      # of the empty ladle's mass on the hooks (beyond the hook blocks): a ladle is hooked
  upright_tilt_deg: 5.0   # below it the ladle is upright (weighed only then)
  pour_drop: 0.02         # of the charge: the measured HM fell that much, the pour began
  new_ladle_rise: 0.2     # of the ladle's capacity: an HM rise after the pour began that only a new ladle explains
  max_input_gap: 10.0     # s without load cells during a charge: its summary is flagged inputs_missing
  weigh_spread: 0.03      # of the capacity: a weighing window spread wider (10-90 %) is no steady ladle

ladle:
  empty_mass: 138600.0    # kg, m_k, Table 2
  aux_pin_distance: 3.673 # m, L, Table 2 (trunnion axis to aux lifting pin)
  aux_pin_angle_deg: 52.0 # beta, Table 2, from the downward vertical, on the side opposite the lip
  interior:               # ASSUMED: frustum of a cone, axis along the ladle z axis
    bottom_radius: 1.95   # m, inner bottom radius
    top_radius: 2.35      # m, inner top (rim) radius
    depth: 4.30           # m, inner bottom to rim
  lip_radius: 0.75        # m, ASSUMED pouring lip curvature R_lip (Eq. 14); lip on the rim, +x side
  trunnion_height: 3.20   # m, ASSUMED h_trun, trunnion axis above the inner bottom, on the axis
  empty_com_height: 2.00  # m, ASSUMED y_k, empty-ladle centre of mass above the inner bottom

crane:
  main_hook_mass: 18000.0 # kg, ASSUMED, both main hooks together (one per trunnion)
  aux_hook_mass: 6000.0   # kg, ASSUMED, aux hook block
  drum_diameter: 1.0      # m, ASSUMED, both hoists
  reeving: 4              # ASSUMED: rope speed = rpm / 60 * pi * drum_diameter / reeving
  geometry:               # ASSUMED crane layout (the paper gives none)
    boom_height: 22.0             # m, main hook boom pivot (joint 1) above the converter floor datum
    main_rope_length: 9.0         # m, initial main hoist rope length (boom pulley to hook joint 1)
    main_hook_length: 2.5         # m, joint 1 (hook top) to joint 2 (trunnion)
    aux_hook_length: 1.5          # m, joint 4 (aux block) to joint 3 (aux pin)
    aux_trolley_offset: -2.894    # m, aux trolley x relative to main trolley at zero tilt (pin under it)
  limits:                 # ASSUMED drive and model limits
    max_hoist_rpm: 600.0          # rev/min, |drum speed|
    max_trolley_speed: 0.7        # m/s, |cross-travel speed|
    min_rope_length: 1.0          # m
    max_rope_length: 30.0         # m
    min_tilt_deg: -10.0           # model range of the ladle tilt
    max_tilt_deg: 120.0
    max_tilt_rate_deg_s: 3.0      # the fastest a planned pour tilts the ladle (and back)

# Table 1: joints 1..4 = main hook-boom, trunnion-main hook, aux pin-aux hook, aux hook-aux block.
joints:
  names: [joint_1_main_hook_boom, joint_2_trunnion_main_hook, joint_3_aux_pin_aux_hook, joint_4_aux_hook_aux_block]
  outer_radius_mm: [133.5, 393.0, 127.0, 101.55]   # R'
  inner_radius_mm: [133.35, 381.0, 114.5, 101.5]   # R
  length_mm: [255.0, 255.0, 273.0, 222.0]          # b
  static_mu: [0.15, 0.35, 0.35, 0.15]
  dynamic_mu: [0.08, 0.35, 0.35, 0.08]
  effective_modulus_gpa: [210.0, 140.0, 140.0, 210.0]  # E (Eq. 4 already applied)
  velocity_tolerance: [1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3] # v_d, rad/s
