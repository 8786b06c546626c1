# A carving skier on a red run: a straight descent of the fall line with serpentine turns (docs/session_truth.md).
# 15 deg is a typical red-run inclination (25-40 % grade); 15 m/s (54 km/h) a fast recreational carver; turn pairs
# every 4 s at 3 m amplitude give +-17 deg of heading and a peak lateral acceleration of 7.4 m/s^2 (0.75 g).
path:
  type: slope
  heading: follow          # the body turns with the skis' direction of travel
  carry: add               # ski clips are usually in place
  start: [0, 0, 0]         # m, G: the top of the run
  heading_deg: 0           # downhill towards north
  slope_deg: 15
  speed_mps: 15
  ramp_s: 6                # s, from rest (g sin(15 deg) minus friction ~ 2.5 m/s^2)
  length_m: 800
  amplitude_m: 3
  period_s: 4
