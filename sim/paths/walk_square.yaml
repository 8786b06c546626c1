# A walk around a 10 m square, counter-clockwise, back to the start, at 1.3 m/s (a comfortable walking speed),
# turning each corner on a 1.5 m radius.
path:
  type: waypoints
  heading: follow
  carry: replace_horizontal  # the walking clip's own drift is replaced by the path
  points: [[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [0, 0, 0]]
  speed_mps: 1.3
  ramp_s: 2
  corner_radius_m: 1.5
