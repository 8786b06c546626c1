# Upper body: pelvis, sternum, head, shoulders, upper arms, forearms, hands (11 sensors; human23 set upper_body).
# docs/virtual_suit.md.
description: "upper body, 11 x Xsens MTw Awinda, 240 Hz"
model: human23
sensors: upper_body
rate_hz: 240
error_preset: xsens_mtw
mounting:
  offset_sigma_m: 0.01
  misalignment_sigma_deg: 3.0
