# A sports hall with a MotionGrid-like UWB system: 9 readers on a 3 x 3 grid over 20 x 20 m at 2.5 m, one tag on
# the back (T8). Ranging noise and NLOS bias of a DW1000 (Decawave DW1000 datasheet: +-10 cm; NLOS bias tens of cm).
description: "sports hall: 9 UWB readers over 20 x 20 m, two-way ranging"
uwb:
  mode: range
  rate_hz: 20
  grid_nx: 3
  grid_ny: 3
  area_x_m: 20
  area_y_m: 20
  area_centre: [0, 0, 2.5]
  tags:
    - {name: back, landmark: T8, lever_arm: [-0.02, 0, 0]}
  sigma_m: 0.10
  nlos_probability: 0.05
  nlos_probability_occluded: 0.8
  nlos_bias_mean_m: 0.3
  body_occlusion: true
  dropout_probability: 0.02
