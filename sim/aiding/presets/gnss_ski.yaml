# Alpine skiing: a 10 Hz single-frequency receiver (u-blox M8/F9 class, standalone with SBAS) with the antenna on
# the helmet. Slow error and noise from the u-blox M8 datasheet (2.5 m CEP horizontal), outages under trees and in
# the start house, multipath jumps near slopes and nets (docs/aiding_synthesis.md, "GNSS").
description: "alpine skiing: 10 Hz GNSS on the helmet, outages, multipath"
gnss:
  rate_hz: 10
  landmark: HeadTop
  lever_arm: [0, 0.03, 0]
  sigma_h_m: 0.3
  sigma_v_m: 0.5
  markov_sigma_h_m: 1.2
  markov_sigma_v_m: 2.0
  markov_tau_s: 60
  velocity: true
  velocity_sigma_mps: 0.05
  latency_s: 0.05
  outages:
    - [1.0, 1.5]
  outage_rate_per_min: 0.5
  outage_mean_duration_s: 4
  multipath_rate_per_min: 1
  multipath_mean_duration_s: 3
  multipath_sigma_h_m: 4
  multipath_sigma_v_m: 6
  multipath_reported: false
baro:
  rate_hz: 25
  landmark: HeadTop
  noise_pa: 1.5
