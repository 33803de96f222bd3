# An operator who twists too hard (five axes): the chisel in air, the wrist
# turns it about y well past the display's 7.5 N m torque, one way and then
# the other, and wrenches it about z with a growing shake. The rotational
# model renders at most 7.5 N m, its walls hold the wanted angle before 60 deg,
# the drive never passes its 65 deg stops nor 1181 deg/s (docs/design.md,
# "Five axes").
scenario:
  name: twist_too_hard
  description: >-
    Chisel in air; twist about y to 12 N m and back to -12 N m, a growing
    shake about z to 10 N m. Beyond the display torque on purpose.
  duration_s: 6.0
  noise:
    force_std_n: 0.05
    torque_std_nm: 0.002
    seed: 20261214
  channels:
    ty:
      - {type: ramp, start_s: 0.2, end_s: 0.7, from: 0.0, to: 12.0}
      - {type: constant, start_s: 0.7, end_s: 2.0, value: 12.0}
      - {type: ramp, start_s: 2.0, end_s: 2.4, from: 12.0, to: -12.0}
      - {type: constant, start_s: 2.4, end_s: 3.6, value: -12.0}
      - {type: ramp, start_s: 3.6, end_s: 4.0, from: -12.0, to: 0.0}
    tz:
      - {type: chirp, start_s: 0.5, end_s: 5.5, amplitude: 10.0, f0_hz: 0.2, f1_hz: 4.0}
    fy:
      # keep the chisel off the tissue (it starts 20 mm before it)
      - {type: constant, start_s: 0.0, end_s: 6.0, value: -0.3}
