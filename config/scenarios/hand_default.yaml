# A hand in the loop (docs/operators.md): the operator's hand holds the chisel
# with an impedance around an intended motion; a mallet strikes the chisel head.
# The drive starts 20 mm before the tissue (config/chisel.yaml). The hand
# approaches at 30 mm/s on average (minimum jerk), aims 1.7 mm past the tissue
# surface (a 0.5 N hold with K_h = 300 N/m), takes three mallet blows, follows
# each blow forward by the advance it expects (Eq 15 at the fixed-chisel peak),
# then pulls back after the split.
scenario:
  name: hand_default
  description: >-
    Hand impedance around an intended approach-hold-follow-retreat motion,
    three mallet blows of 0.43 m/s (about 75 N against a fixed chisel), sensor noise.
  duration_s: 5.0
  noise:
    force_std_n: 0.05
    torque_std_nm: 0.002
    seed: 20190101
  hand:
    stiffness_n_m: [200.0, 300.0, 200.0]
    damping_ns_m: [8.0, 10.0, 8.0]
    intent:
      y:
        - {time_s: 0.3, position_m: -0.02}
        - {time_s: 1.0, position_m: 0.00167}
        - {time_s: 2.05, position_m: 0.00167}
        - {time_s: 2.2, position_m: 0.00607}
        - {time_s: 2.55, position_m: 0.00607}
        - {time_s: 2.7, position_m: 0.01047}
        - {time_s: 3.05, position_m: 0.01047}
        - {time_s: 3.2, position_m: 0.01487}
        - {time_s: 3.6, position_m: 0.01487}
        - {time_s: 4.2, position_m: 0.0}
  mallet:
    mass_kg: 0.3
    contact_stiffness_n_m: 1.0e5
    channel: fy
    blows:
      - {time_s: 2.0, speed_m_s: 0.43}
      - {time_s: 2.5, speed_m_s: 0.43}
      - {time_s: 3.0, speed_m_s: 0.43}
