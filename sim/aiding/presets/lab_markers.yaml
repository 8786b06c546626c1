# A gait lab: optical markers on the lab set (default_marker_landmarks) at 100 Hz, 0.5 mm noise (Vicon/Qualisys
# class residuals), 3 % occlusion in gaps of 0.15 s; the floor at z = 0.
description: "gait lab: optical markers at 100 Hz"
markers:
  rate_hz: 100
  noise_m: 0.0005
  occlusion_fraction: 0.03
  occlusion_mean_duration_s: 0.15
contact:
  floor_z_m: 0
  height_threshold_m: 0.03
  speed_threshold_mps: 0.25
