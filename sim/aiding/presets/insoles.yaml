# Pressure insoles in both shoes (Moticon/pedar class): 100 Hz, force noise 5 N, CoP noise 5 mm, 10 N threshold.
description: "pressure insoles, both feet"
insoles:
  rate_hz: 100
  right_foot: RightFoot
  left_foot: LeftFoot
  force_noise_n: 5
  cop_noise_m: 0.005
  force_threshold_n: 10
