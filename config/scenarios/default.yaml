# The story of the paper's Fig 13/14 on the chiseling axis (y): the operator
# moves the chisel in air, is stopped at the tissue edge (y = 0), retreats,
# comes back into contact, presses, strikes three mallet blows that advance
# the supported object until the tissue splits, then lets go.
scenario:
  name: default
  description: >-
    Move in air, stop at the tissue edge, retreat, contact again, press,
    three mallet blows, split, release. Sensor noise on, fixed seed.
  duration_s: 7.5
  noise:
    force_std_n: 0.05
    torque_std_nm: 0.002
    seed: 20190101
  channels:
    fy:
      # move toward the tissue (starts 20 mm before it) and push against it
      - {type: ramp, start_s: 0.3, end_s: 0.6, from: 0.0, to: 0.6}
      - {type: constant, start_s: 0.6, end_s: 1.6, value: 0.6}
      - {type: ramp, start_s: 1.6, end_s: 1.9, from: 0.6, to: 5.0}
      - {type: constant, start_s: 1.9, end_s: 2.4, value: 5.0}
      # retreat
      - {type: ramp, start_s: 2.4, end_s: 2.7, from: 5.0, to: -0.8}
      - {type: constant, start_s: 2.7, end_s: 3.1, value: -0.8}
      # come back, contact again, then hold the chisel lightly on the tissue
      - {type: ramp, start_s: 3.1, end_s: 3.4, from: -0.8, to: 0.8}
      - {type: constant, start_s: 3.4, end_s: 3.9, value: 0.8}
      - {type: ramp, start_s: 3.9, end_s: 4.2, from: 0.8, to: 0.2}
      - {type: constant, start_s: 4.2, end_s: 5.8, value: 0.2}
      # three mallet blows: a mallet impact lasts a few milliseconds (2 ms
      # here); Eq 15 advances z by 4.1, 4.4, 4.8 mm, so the third splits it
      - {type: blow, time_s: 4.6, peak: 70.0, width_s: 0.002}
      - {type: blow, time_s: 5.0, peak: 75.0, width_s: 0.002}
      - {type: blow, time_s: 5.4, peak: 80.0, width_s: 0.002}
      # after the split: pull back, then let go
      - {type: ramp, start_s: 5.8, end_s: 5.9, from: 0.2, to: -2.0}
      - {type: ramp, start_s: 5.9, end_s: 6.5, from: -2.0, to: 0.0}
    fx:
      # a little sideways wobble of the hand
      - {type: sine, start_s: 0.0, end_s: 7.5, amplitude: 0.2, frequency_hz: 0.7}
    # a small wrist twist (five axes: phi_y, phi_z; ignored with three)
    ty:
      - {type: sine, start_s: 0.0, end_s: 7.5, amplitude: 0.03, frequency_hz: 0.4}
    tz:
      - {type: sine, start_s: 0.0, end_s: 7.5, amplitude: 0.03, frequency_hz: 0.25}
