# The full-body settings of the UWB sprint (uwb_sprint.yaml; docs/aiding_scenarios.md, "UWB sprint").
#   kinetrack process sprint.ktr -o out --declination 3 --config examples/scenarios/uwb_sprint_body.yaml \
#       --aiding examples/scenarios/uwb_sprint.yaml -q
body:
  # Validated with the per-sensor covariance and its common states at 60 Hz (before the dense default of
  # 2026-12-13, docs/body_engine.md "The common-mode errors"): kept so until re-measured with the dense one.
  covariance: per_sensor
  correction_rate_hz: 60
  # The whole body's common translation (body_filter.h): with the per-sensor covariance alone every joint link
  # shrinks the position variance as if it knew where the body is, and a third of the ranges are gated while the
  # body drifts off (measured: 950 of 2971 ranges gated, pelvis 1.3 m RMS). Its acceleration error: the common tilt
  # error times g at a sprint's accelerations, with margin (as the skier).
  body_acc_noise_density: 0.2   # m/s^2/sqrt(Hz)
  init_body_position_sigma: 0.1 # m: anchored on the multilateration of the still pose (a few cm)
  init_body_velocity_sigma: 0.1 # m/s: standing still
