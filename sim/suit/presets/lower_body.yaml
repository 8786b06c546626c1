# Lower body: pelvis, upper legs, lower legs, feet (7 sensors; human23 set lower_body). docs/virtual_suit.md.
description: "lower body, 7 x Xsens MTw Awinda, 240 Hz"
model: human23
sensors: lower_body
rate_hz: 240
error_preset: xsens_mtw
mounting:
  offset_sigma_m: 0.01
  misalignment_sigma_deg: 3.0
