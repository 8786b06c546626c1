# Speed skating on a 400 m oval: an RF local positioning system (Inmotio/LPM class: ~1000 Hz shared by the tags,
# 25 Hz per tag here, ~0.1 m accuracy, tens of ms latency). Tags on the helmet and the back.
description: "ice rink: LPM tags on helmet and back, 25 Hz each"
lpm:
  rate_hz: 25
  tags:
    - {name: helmet, landmark: HeadTop, lever_arm: [0, 0.02, 0]}
    - {name: back, landmark: T8, lever_arm: [-0.02, 0, 0]}
  sigma_h_m: 0.10
  sigma_v_m: 0.20
  latency_s: 0.03
  dropout_probability: 0.01
  time_multiplexed: true
