# The full-body settings of the speed skater (skater_lpm_no_mag.yaml; docs/aiding_scenarios.md, "Skater"), the
# skier's reasoning (skier_no_mag_body.yaml) applied to flat ice at 12 m/s.
#   kinetrack process skate.ktr -o out --declination 3 --config examples/scenarios/skater_body.yaml \
#       --aiding examples/scenarios/skater_lpm_no_mag.yaml -q
# The default dense covariance (docs/body_engine.md "The common-mode errors"): measured 2026-12-13 (seed 1, the
# docs' commands) pelvis 3-D RMSE 0.134 m, laps +0.03 % / +0.08 %, heading 2.9 deg at motion + 10 s and 1.1 deg RMS
# after. The per-sensor covariance with a common heading state and re-acquisition (this file before) gave 44.9 m and
# +1.40 % / +21.3 % on the same recording; with the dense covariance the common heading state only adds noise (4.7
# deg at + 10 s, laps -0.15 % / -0.10 %), so it is off.
body:
  use_magnetometer: false       # the rink's steel cooling pipes: tens of uT at the feet; the LPM track gives the heading
  acc_noise_density: 0.1        # m/s^2/sqrt(Hz): g-level accelerations in the bends (as the skier)
  link_velocity_sigma: 0.1      # m/s: carries the helmet tag's information to the whole body
  body_acc_noise_density: 0.2   # m/s^2/sqrt(Hz): the body's common translation
  init_body_position_sigma: 0.3 # m: anchored on the mean of ~50 LPM fixes (0.1 m each) in the still pose
  init_body_velocity_sigma: 0.1 # m/s: standing still at the start
contacts:
  scenario: sliding
