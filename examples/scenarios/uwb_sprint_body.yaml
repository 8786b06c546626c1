# The full-body settings of the UWB sprint (uwb_sprint.yaml; docs/aiding_scenarios.md, "UWB sprint").
#   kinetrack process sprint.ktr -o out --declination 3 --config examples/scenarios/uwb_sprint_body.yaml \
#       --aiding examples/scenarios/uwb_sprint.yaml -q
body:
  # The default dense covariance (docs/body_engine.md "The common-mode errors") plus the whole body's common
  # translation: at a sprint's accelerations the common tilt error times g moves the whole body, which the ranges
  # see and the links do not. Measured 2026-12-13 (seed 1, docs/aiding_scenarios.md "UWB sprint on the full body"):
  # pelvis 3-D RMSE 0.742 m (per_sensor + common translation, 638 of 2971 ranges gated) -> 0.197 m (dense, 41
  # gated; vertical 0.18 m) -> 0.061 m (dense + common translation, 38 gated; horizontal 0.056 m).
  body_acc_noise_density: 0.2   # m/s^2/sqrt(Hz): the common tilt error times g, with margin (as the skier)
  init_body_position_sigma: 0.1 # m: anchored on the multilateration of the still pose (a few cm)
  init_body_velocity_sigma: 0.1 # m/s: standing still
