# A realistic ball-screw force display: the paper's drive constants (Eq 8) with what a
# real servo axis and a 6-axis F/T sensor add. Each value, its source or the
# assumption behind it: docs/design.md, "Device files".
/chisel/drive_sim:
  ros__parameters:
    # One 1 kHz fieldbus cycle to the servo (cyclic synchronous velocity) and half a
    # cycle back for the encoder's position: 1.5 ms of loop delay in all.
    delay.command_s: 0.001
    delay.measurement_s: 0.0005
    # Ball-screw friction as the velocity loop leaves it: F_c / (m / T_m) with F_c ~ 15 N,
    # m = 17 kg, T_m = 4.9 ms would be ~4 mm/s for a proportional loop; the servo's
    # integrating velocity loop leaves about an eighth of it. z carries the vertical load.
    friction.coulomb_m_s: [0.0005, 0.0005, 0.0006]
    friction.smoothing_m_s: 0.001
    friction.viscous: [0.005, 0.005, 0.005]
    # Lead 10 mm; the Coulomb level varies by +-0.2 mm/s (+-40 %) along it, as a
    # ball screw's preload drag does.
    friction.ripple_m_s: [0.0002, 0.0002, 0.0002]
    friction.ripple_period_m: [0.01, 0.01, 0.01]
    # A velocity loop of finite stiffness yields under the operator's force.
    servo_compliance_m_s_per_n: [2.0e-5, 2.0e-5, 2.0e-5]
    # 17-bit encoder on a 10 mm lead: 10 mm / 2^17.
    encoder.resolution_m: 7.63e-8
    encoder.resolution_rad: 4.79e-5
    # Peak current: the 17 kg carriage at ~6 g.
    acceleration_limit_m_s2: [60.0, 60.0, 60.0]
/chisel/force_sensor:
  ros__parameters:
    # What is left of a strain-gauge F/T sensor's offset after zeroing
    # (/chisel/force_sensor/zero), and a slow thermal drift. An untared offset of
    # tenths of a newton would drive the 2 kg, 20 N s/m model in air at ~30 mm/s.
    bias: [0.01, -0.01, 0.02, 0.001, -0.001, 0.0005]
    drift_per_s: [0.0005, -0.0005, 0.001, 0.0, 0.0, 0.0]
    # The sensor loaded by the chisel and its rotational mechanism resonates well
    # below its unloaded ~5 kHz.
    bandwidth.enabled: true
    bandwidth.natural_frequency_hz: [800.0, 800.0, 800.0, 800.0, 800.0, 800.0]
    bandwidth.damping_ratio: [0.4, 0.4, 0.4, 0.4, 0.4, 0.4]
    # The chisel and its holder beyond the measuring plane.
    inertial_mass_kg: 0.35
