# A sparse 6-sensor suit (pelvis, head, wrists, feet), the layout of sparse-IMU pose estimation (e.g. Huang et al.,
# "Deep Inertial Poser", 2018, uses pelvis, head, wrists and knees/ankles). The forearm sites sit near the wrist.
# docs/virtual_suit.md.
description: "sparse 6-sensor suit: pelvis, head, wrists, feet; Xsens MTw Awinda, 60 Hz"
model: human23
sensors: [Pelvis, Head, RightForeArm, LeftForeArm, RightFoot, LeftFoot]
rate_hz: 60
error_preset: xsens_mtw
mounting:
  offset_sigma_m: 0.01
  misalignment_sigma_deg: 3.0
