# Device family lab16 (README.md): 1 ms loop delay, T_m x 1.3, K_m x 1.2,
# ball-screw friction, 17-bit encoder, sensor resonance 800 Hz.
/chisel/drive_sim:
  ros__parameters:
    time_constant_s: [0.006409, 0.006383, 0.007488]
    gain: [1.2, 1.2, 1.2]
    delay.command_s: 0.0005
    delay.measurement_s: 0.0005
    friction.coulomb_m_s: [0.0005, 0.0005, 0.0006]
    friction.smoothing_m_s: 0.001
    friction.viscous: [0.005, 0.005, 0.005]
    friction.ripple_m_s: [0.0002, 0.0002, 0.0002]
    friction.ripple_period_m: [0.01, 0.01, 0.01]
    servo_compliance_m_s_per_n: [2.0e-5, 2.0e-5, 2.0e-5]
    encoder.resolution_m: 7.63e-8
    encoder.resolution_rad: 4.79e-5
    acceleration_limit_m_s2: [60.0, 60.0, 60.0]
/chisel/force_sensor:
  ros__parameters:
    bias: [0.01, -0.01, 0.02, 0.001, -0.001, 0.0005]
    bandwidth.enabled: true
    bandwidth.natural_frequency_hz: [800.0, 800.0, 800.0, 800.0, 800.0, 800.0]
    bandwidth.damping_ratio: [0.4, 0.4, 0.4, 0.4, 0.4, 0.4]
    inertial_mass_kg: 0.35
