# A 400 m long-track speed-skating oval (ISU Special Regulations & Technical Rules, Speed Skating: two 180 deg
# curves, inner curve radius 25-26 m, 4 m lanes, the length measured 0.5 m from each lane's inner edge; one lap is
# two straights, one inner and one outer curve). With a 26 m inner radius the measured curves are 26.5 m and 30.5 m;
# their mean, 28.5 m, is the single travelled bend radius here, and the straights are (400 - pi (26.5 + 30.5)) / 2 =
# 110.46 m, so that a lap is 400.00 m. 12 m/s (43 km/h) is a long-distance race pace.
path:
  type: oval
  heading: follow
  carry: add
  start: [0, 0, 0]         # m, G: start of the home straight
  heading_deg: 0
  straight_m: 110.46
  radius_m: 28.5
  transition_m: 10         # m, curvature ramp centred on each straight/bend join
  speed_mps: 12
  ramp_s: 4
  laps: 2
  direction: ccw           # races turn left
