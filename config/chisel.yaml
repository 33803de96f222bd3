# Parameters of the chisel force display, in the ROS 2 parameter-file format:
#   ros2 run chisel_virtual_model virtual_model --ros-args --params-file config/chisel.yaml
# The in-process simulator (`chisel sim`) and `chisel graph` read the same file.
# Defaults are the paper's values; every name, unit and range is listed in
# docs/parameters.md and in each node's parameter descriptors.

/**:
  ros__parameters:
    control_period_s: 0.001        # 1 kHz control rate
    timing_mode: realtime          # realtime | lockstep (chisel graph sets it per run)
    axes: 5                        # 5: x y z phi_y phi_z; 3: x y z (docs/design.md, "Five axes")

/chisel/force_sensor:
  ros__parameters:
    source: scenario               # scenario | bag (operator replay) | netft (a real sensor)
    scenario_file: config/scenarios/default.yaml
    frame_id: force_sensor
    # The sensor's own dynamics, every effect off: the paper's ideal sensor
    # (docs/design.md, "The force sensor model").
    bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]         # fx fy fz [N], tx ty tz [N m]
    drift_per_s: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # [N/s], [N m/s], linear from the start
    bandwidth:                     # resonance, second-order low pass per component
      enabled: false
      natural_frequency_hz: [1500.0, 1500.0, 1500.0, 1500.0, 1500.0, 1500.0]   # assumed
      damping_ratio: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]                      # assumed
    inertial_mass_kg: 0.0          # chisel mass the sensor carries: reads F_h - m a
    inertial_inertia_kg_m2: 0.0    # its inertia about phi_y, phi_z (axes: 5)
    tare:                          # zeroing, service /chisel/force_sensor/zero
      window_samples: 200
      max_speed_m_s: 0.001
      max_rate_rad_s: 0.01
    netft:                         # source: netft, an ATI Net F/T (docs/design.md)
      address: 192.168.1.1         # ATI's factory default
      port: 49152
      counts_per_force: 1000000.0  # the calibration's (the sensor's web page)
      counts_per_torque: 1000000.0
      status_mask: 4294967295      # reject a record with any status bit set
      answer_timeout_s: 1.0
    watchdog:                      # a Net F/T record older than this is not published:
      timeout_s: 0.003             # the controller's watchdog.timeout_s, the same value

/chisel/virtual_model:
  ros__parameters:
    chiseling_axis: 'y'             # quoted: YAML 1.1 (rcl) reads a bare y as true
    low_pass:
      cutoff_rad_s: 10.0           # w_f, Eq 17
    contact:                       # Table 1 (a), contacting hard tissue
      mass_kg: 100.0
      damping_ns_m: 12000.0
      stiffness_n_m: 360000.0
    air:                           # Table 1 (b), chisel in air
      mass_kg: 2.0
      damping_ns_m: 20.0
    tissue:
      width_m: 0.01                # delta
    blow:
      dead_band_n: 30.0            # F_d, Eq 16
      hysteresis_n: 2.0
      advance_slope_m_per_n: 6.38e-5   # Eq 15
      advance_offset_m: -3.81e-4
    situation:                     # Eq 14 (docs/design.md, "Contact without chatter")
      exit_lookahead_s: 0.02       # tau: a drive moving out is judged at x_d + tau v_d; 0: as printed
      model_contact: true          # the reference is also in contact while itself in the tissue; false: as printed
      entry_sync: true             # conventional's model enters contact where the drive will rest; false: as printed
      entry_sync_lag_s: 0.0054     # that rest: x_d + this v_d (T_m of y and half a period)
    workspace:                     # walls 5 mm before the drive's hard stops (docs/design.md)
      walls: true
      min_m: [-0.14, -0.14, -0.14]
      max_m: [0.14, 0.14, 0.14]
      stiffness_n_m: 1.0e5
      damping_ns_m: 900.0
    force_range_n: 2000.0
    rotation:                      # phi_y, phi_z (axes: 5); values chosen in docs/design.md
      contact:                     # blade in the cut: tilting it is resisted
        inertia_kg_m2: 0.36
        damping_nms_rad: 14.4
        stiffness_nm_rad: 144.0
      air:
        inertia_kg_m2: 0.05
        damping_nms_rad: 0.5
      workspace:                   # walls 5 deg before the drive's 65 deg stops
        min_rad: [-1.047198, -1.047198]
        max_rad: [1.047198, 1.047198]
        stiffness_nm_rad: 2500.0
        damping_nms_rad: 22.0
      torque_limit_nm: 7.5         # the display's torque range (paper section 2)
      torque_range_nm: 100.0

/chisel/admittance:
  ros__parameters:
    controller: two_dof            # two_dof | conventional | model_following
    phase_lead:                    # C(s) = k (1 + alpha T s) / (1 + T s), Eq 18
      gain_per_s: 3.0
      alpha: 1.46
      time_constant_s: 0.42
    model_following:               # docs/design.md, "The model-following controller"
      gain_per_s: 30.0             # C_mf: the form of Eq 18, 10x the gain
      alpha: 1.46
      time_constant_s: 0.42
      integral_per_s: 2.0          # + k w_i / s: the drive's d and a wrong K_m (design.md)
      integral_speed_m_s: 0.005    # ... grown only while |v_ref| is below this
      drive_time_constant_s: [0.00493, 0.00491, 0.00576]   # the drive it inverts (Eq 8)
      drive_gain: [1.0, 1.0, 1.0]
    velocity_limit_m_s: 0.76
    rotation:                      # phi_y, phi_z (axes: 5)
      phase_lead:                  # the rotational drive has the translations' form
        gain_per_s: 3.0
        alpha: 1.46
        time_constant_s: 0.42
      model_following:
        gain_per_s: 30.0
        integral_speed_rad_s: 0.1
        drive_time_constant_s: [0.005, 0.005]
        drive_gain: [1.0, 1.0]
      velocity_limit_rad_s: 20.61  # 1181 deg/s
    switch_ramp_s: 0.05
    watchdog:
      timeout_s: 0.003             # the force sensor's (source: netft) must be the same

/chisel/drive_sim:
  ros__parameters:
    time_constant_s: [0.00493, 0.00491, 0.00576]   # T_m x, y, z, Eq 8
    gain: [1.0, 1.0, 1.0]                          # K_m
    velocity_limit_m_s: 0.76
    travel_min_m: [-0.145, -0.145, -0.145]
    travel_max_m: [0.145, 0.145, 0.145]
    initial_position_m: [0.0, -0.02, 0.0]
    rotation:                      # phi_y, phi_z (axes: 5); T_m, K_m assumed (docs/design.md)
      time_constant_s: [0.005, 0.005]
      gain: [1.0, 1.0]
      velocity_limit_rad_s: 20.61  # 1181 deg/s
      travel_rad: 1.134464         # hard stops at +-65 deg
      friction:
        coulomb_rad_s: [0.0, 0.0]
        smoothing_rad_s: 0.05
        viscous: [0.0, 0.0]
      servo_compliance_rad_s_per_nm: [0.0, 0.0]
      acceleration_limit_rad_s2: [0.0, 0.0]          # 0: no limit
    # A real drive's imperfections, all off: the ideal drive of Eq 8
    # (docs/design.md, "The device model: delay, friction, quantization, limits").
    delay:
      command_s: 0.0               # any value 0-5 ms, not only whole periods
      measurement_s: 0.0
    friction:                      # equivalent velocity disturbances d (Eq 1)
      coulomb_m_s: [0.0, 0.0, 0.0]                   # d = -C tanh(v / smoothing)
      smoothing_m_s: 0.005
      viscous: [0.0, 0.0, 0.0]                       # d = -b v
      ripple_m_s: [0.0, 0.0, 0.0]                    # d = A sin(2 pi x / period)
      ripple_period_m: [0.005, 0.005, 0.005]
    servo_compliance_m_s_per_n: [0.0, 0.0, 0.0]      # d = c F
    encoder:
      resolution_m: 0.0            # 0: exact position and velocity
      resolution_rad: 0.0
    acceleration_limit_m_s2: [0.0, 0.0, 0.0]         # 0: no limit
    command_timeout_s: 0.003
