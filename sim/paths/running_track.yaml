# A standard 400 m athletics track (IAAF Track and Field Facilities Manual 2008, 2.2.1.1: radius 36.50 m to the
# kerb, straights 84.39 m; lane 1 is measured 0.30 m outside the kerb, so the running line has radius 36.80 m and
# 2 x 84.39 + 2 pi 36.80 = 400.00 m). 5 m/s is a 80 s lap.
path:
  type: oval
  heading: follow
  carry: replace_horizontal  # a running clip's own progression is replaced by the track
  start: [0, 0, 0]
  heading_deg: 0
  straight_m: 84.39
  radius_m: 36.8
  transition_m: 10
  speed_mps: 5
  ramp_s: 3
  laps: 1
  direction: ccw
