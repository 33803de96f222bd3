# hand_random at scale: 1000 operators drawn from the same ranges and seed as
# hand_random.yaml: its first 32 members are hand_random's 32 operators. The input
# of the evaluation-at-scale figure (docs/results.md,
# "chisel evaluate at scale"):
#   time chisel evaluate config/scenarios/families/hand_random_1000.yaml --controller all
family:
  name: hand_random_1000
  description: hand impedance, tremor, hold, approach, blows and noise drawn at random
  sampler: {type: random, count: 1000, seed: 7}
  parameters:
    hold_force_n: {min: 0.2, max: 2.0}
    approach_speed_m_s: {min: 0.01, max: 0.08, log: true}
    blow_count: [2, 3, 4]
    mallet_speed_m_s: {min: 0.3, max: 0.7}
    contact_stiffness_n_m: {min: 3.0e4, max: 3.0e5, log: true}
    tremor_amplitude_n: {min: 0.0, max: 0.3}
    tremor_frequency_hz: {min: 8.0, max: 12.0}
    hand_stiffness_n_m: {min: 100.0, max: 500.0}
    hand_damping_ns_m: {min: 5.0, max: 20.0}
    noise_force_std_n: {min: 0.0, max: 0.1}
