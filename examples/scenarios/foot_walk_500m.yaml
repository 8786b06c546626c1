# Foot-mounted pedestrian navigation (issue 5, scenario "a foot-mounted walk of 500 m with turns"): one IMU on the
# right foot, zero-velocity updates in stance, no aiding. The magnetometer gives the heading at the alignment and,
# with the zupt: section's heading aids (defaults: mag_heading and still_bias on, hdr and hde off), a heading update
# from the mean field of every stance that looks undisturbed (docs/zero_velocity.md, "Heading aids").
#
#   kinetrack evaluate nav examples/scenarios/foot_walk_500m.yaml          # simulate + navigate + report, per suit
#   kinetrack navigate --recording rec.ktr --imu-stream imu_RightFoot --zupt \
#       --config examples/scenarios/foot_walk_500m.yaml --truth rec_truth.ktr     # the same navigation by hand
#
# docs/navigation.md ("Foot-mounted evaluation") gives the figures and explains the two errors the report prints;
# "Where the stride error comes from" shows why the final error of this nearly closed path cancels a stride-length
# error, and that the simulated feet skate (the along-track stride error of the "strides:" log line is the figure).
scenario:
  motion: data/mocap/cmu_02_01_walk.bvh
  path: sim/paths/foot_500m.yaml
  suits: full_body_mtx,full_body       # Xsens MTx at 120 Hz, MTw Awinda at 240 Hz
  imu_stream: imu_RightFoot
  duration_s: 420                      # ignored with the gait pace: the clips repeat until they cover the path (~984 s)
  seed: 1
  zupt: true
nav:
  use_magnetometer: true               # the heading at alignment (a ZUPT navigator cannot observe it)
  declination_deg: 3                   # the lab scene's declination
zupt:
  detector: shoe
  mag_heading: true                    # stance magnetometer heading (norm/dip/stability checks, chi^2 gate)
  still_bias: true                     # gyro bias from stances longer than still_min_s that are truly still
  hdr: false                           # heuristic drift reduction: for a magnetically hostile site (steel floor)
  pivot_height_m: 0.05                 # contact-point ZUPT: the instep IMU's height above the sole (0: classic ZUPT)
