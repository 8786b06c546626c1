# The full-body settings of the speed skater (skater_lpm_no_mag.yaml; docs/aiding_scenarios.md, "Skater"), the
# skier's reasoning (skier_no_mag_body.yaml) applied to flat ice at 12 m/s.
#   kinetrack process skate.ktr -o out --declination 3 --config examples/scenarios/skater_body.yaml \
#       --aiding examples/scenarios/skater_lpm_no_mag.yaml -q
body:
  # Validated with the per-sensor covariance and its common states at 60 Hz (before the dense default of
  # 2026-12-13, docs/body_engine.md "The common-mode errors"): kept so until re-measured with the dense one.
  covariance: per_sensor
  correction_rate_hz: 60
  use_magnetometer: false       # the rink's steel cooling pipes: tens of uT at the feet; the LPM track gives the heading
  acc_noise_density: 0.1        # m/s^2/sqrt(Hz): g-level accelerations in the bends (as the skier)
  link_velocity_sigma: 0.1      # m/s: carries the helmet tag's information to the whole body
  body_acc_noise_density: 0.2   # m/s^2/sqrt(Hz): the body's common translation (without it the fixes are gated)
  init_body_position_sigma: 0.3 # m: anchored on the mean of ~50 LPM fixes (0.1 m each) in the still pose
  init_body_velocity_sigma: 0.1 # m/s: standing still at the start
  # The body's common heading (body_filter.h; docs/body_engine.md): on the straights no fix sees the yaw and the
  # links make every sensor claim 1-2 deg; this state keeps the whole body's yaw uncertainty honest (a random walk)
  # so that the LPM fixes on the bends turn the body back. Measured on the skater (docs/aiding_scenarios.md,
  # "Skater", 16:10): 0.003-0.03 rad/sqrt(s) alone still lost the body (after 30-45 s instead of 25 s); 0.1 with
  # the re-acquisition below held it (pelvis 3.1 m RMS, laps +1.27 % / +0.98 %).
  body_heading_rw: 0.1          # rad/sqrt(s)
  init_body_heading_sigma: 0.2  # rad: until the LPM chord sets the heading
  # Re-acquisition: every LPM fix gated for 1 s widens the common translation (1 m), velocity (0.5 m/s) and
  # heading (0.5 rad) so that the fixes pull the body back (2 s and 0.2 rad: 120 m RMS, lost again).
  aiding_reacquire_s: 1.0             # s
  aiding_reacquire_heading_sigma: 0.5 # rad
contacts:
  # Skates glide: a flat-floor contact (zero velocity at the touch-down point) would stop a foot moving at 12 m/s.
  # Sliding contacts constrain the height above the ice and the vertical velocity only.
  scenario: sliding
