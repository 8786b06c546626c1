# The skier of skier_body.yaml without magnetometers: the heading comes from the GNSS velocity once the skier moves
# (the GNSS module sets it, then the turns keep it observable). docs/aiding_scenarios.md, "Skier".
#   kinetrack process ski.ktr -o out --declination 3 --config examples/scenarios/skier_no_mag_body.yaml \
#       --aiding examples/scenarios/skier_gnss_baro.yaml -q
body:
  # The default dense covariance: measured 2026-12-13 against the per-sensor one at 60 Hz (docs/aiding_scenarios.md,
  # "Skier", the table "With the dense covariance") better on every figure.
  use_magnetometer: false     # heading from the GNSS motion (issue 5: <= 2 deg within 10 s of motion)
  # Per-sensor accelerometer error: the default (0.01, walking with contacts every step) is too confident for a
  # skier at 15 m/s in 0.75 g turns with ski chatter: the unmodelled accelerometer bias, scale and axis errors under
  # g-level accelerations (0.1-0.3 % of 10 m/s^2) and soft-tissue vibration integrate to velocity errors no contact
  # removes. 0.1 m/s^2/sqrt(Hz): 0.1 m/s after 1 s. With 0.01 the per-sensor velocities claim mm/s, the GNSS
  # velocity is gated and the body's orientation drifts away (docs/aiding_scenarios.md, "Skier").
  acc_noise_density: 0.1        # m/s^2/sqrt(Hz)
  # Velocity links: the joints' velocity agrees from either end (m/s). They carry the GNSS velocity of the helmet
  # to the whole body, as the contacts carry a stance foot's zero velocity when walking.
  link_velocity_sigma: 0.1      # m/s
  # The whole body's common translation state: without floor contacts nothing but the aiding knows where the body
  # is, and the per-sensor covariance alone would claim centimetres (body_filter.h). Its acceleration error: the
  # sensors' common tilt error times g (0.5-1 deg in a turn: 0.1-0.17 m/s^2) plus accelerometer bias, with margin.
  body_acc_noise_density: 0.2   # m/s^2/sqrt(Hz)
  init_body_position_sigma: 3.0 # m: the start is anchored to the mean GNSS fix, whose slow error is metres
  init_body_velocity_sigma: 0.1 # m/s: standing still in the start house
contacts:
  # A skier's feet slide at 15 m/s down a 20 deg slope: a floor contact (zero foot velocity, a fixed height) is
  # wrong there, and the slope's height changes along the run, so a sliding contact's fixed height is wrong too.
  # Contacts off: the joints carry the body, the GNSS and the barometer place it.
  scenario: none
