# 24 operators on a grid (docs/operators.md, "Scenario families"): how hard the
# hand holds the chisel on the tissue, how fast it approaches, how fast the
# mallet comes down and how stiff the contact is. The rest takes the defaults:
# K_h = 300 N/m, B_h = 10 N*s/m, 0.3 kg mallet, three blows 0.5 s apart,
# 0.1 N tremor at 9 Hz, 0.05 N sensor noise.
#   chisel evaluate config/scenarios/families/hand_grid.yaml --controller both
family:
  name: hand_grid
  description: hold force x approach speed x mallet speed x contact stiffness
  sampler: {type: grid, seed: 1}
  parameters:
    hold_force_n: [0.3, 1.5]
    approach_speed_m_s: [0.02, 0.06]
    mallet_speed_m_s: [0.35, 0.45, 0.6]
    contact_stiffness_n_m: [3.0e4, 3.0e5]
    tremor_amplitude_n: 0.1
    tremor_frequency_hz: 9.0
