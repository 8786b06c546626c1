# Long-track speed skating: two laps of a 400 m oval at 12 m/s (sim/paths/ice_rink_oval.yaml) over a rink whose
# steel cooling pipes (every 0.1 m, 5 cm under the ice) cover the whole oval: the feet's magnetometers see tens of
# uT of disturbance, the head about a uT. The place is the Thialf rink, Heerenveen; its field values are round
# approximations of the IGRF (inclination ~67 deg, declination ~2 deg, ~49.5 uT).
description: "speed-skating oval on steel cooling pipes (Thialf, Heerenveen)"
origin: {name: Heerenveen, latitude_deg: 52.9581, longitude_deg: 5.9335, height_m: 45}
gravity_mps2: 9.81
magnetic:
  description: "400 m oval over a grid of steel cooling pipes"
  inclination_deg: 67.0
  declination_deg: 2.0
  magnitude_uT: 49.5
  disturbance_threshold_uT: 2.0
  disturbances:
    - type: ice_rink
      name: cooling_pipes
      corner: [-34.0, -6.0]        # m: the oval spans x -28.5..139, y 0..57 (ice_rink_oval) plus the body's sway
      size_m: [178.0, 69.0]
      pipe_axis: x
      pipe_spacing_m: 0.1
      depth_m: 0.05
      segment_length_m: 1.0
      remanent_sigma_Am: 4.0
      induced_Am2_per_uT_m: 0.2
      cutoff_m: 1.5
path: ice_rink_oval
