# The operator keeps pushing after the split (docs/design.md, "Workspace walls"):
# the chisel starts 20 mm before the tissue, is pressed onto it with 5 N, takes
# three 10 ms blows (Eq 15: 3.4, 4.7, 5.4 mm), splits on the third and is pushed
# on with 5 N for two more seconds. In air 5 N drives the virtual chisel at up to
# F/c = 0.25 m/s: without workspace walls the reference runs far past the drive's
# 145 mm hard stop; with them it stops at the 140 mm wall.
scenario:
  name: push_through
  description: >-
    Press 5 N onto the tissue, three 10 ms mallet blows, split, keep pushing 5 N
    for two seconds, let go. Sensor noise on, fixed seed.
  duration_s: 7.0
  noise:
    force_std_n: 0.05
    torque_std_nm: 0.002
    seed: 20190101
  channels:
    fy:
      - {type: ramp, start_s: 0.3, end_s: 1.0, from: 0.0, to: 5.0}
      - {type: constant, start_s: 1.0, end_s: 6.0, value: 5.0}
      - {type: ramp, start_s: 6.0, end_s: 6.3, from: 5.0, to: 0.0}
      - {type: blow, time_s: 2.5, peak: 60.0, width_s: 0.01}
      - {type: blow, time_s: 3.0, peak: 80.0, width_s: 0.01}
      - {type: blow, time_s: 3.5, peak: 90.0, width_s: 0.01}
