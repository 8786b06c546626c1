# The full MVN-like suit: 17 sensors (pelvis, sternum, head, shoulders, upper arms, forearms, hands, upper legs,
# lower legs, feet) on human23's full_body set, Xsens MTw Awinda error model at the MVN rate of 240 Hz.
# Format and defaults: docs/virtual_suit.md, "Suit file".
description: "full body, 17 x Xsens MTw Awinda, 240 Hz"
model: human23
sensors: full_body
rate_hz: 240
error_preset: xsens_mtw
mounting:
  offset_sigma_m: 0.01          # m, along the skin, per axis
  misalignment_sigma_deg: 3.0   # deg, per axis of S
