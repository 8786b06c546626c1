# An ice rink: a 60 m x 30 m grid of steel cooling pipes every 0.1 m, 5 cm under the ice. Near the ice the field is
# disturbed by tens of uT (magnetometers on the feet become useless); at head height by about a uT.
# docs/virtual_suit.md, "Magnetic environment".
magnetic:
  description: "ice rink: steel cooling pipes every 0.1 m under the ice"
  inclination_deg: 64.0
  declination_deg: 3.0
  magnitude_uT: 48.5
  disturbance_threshold_uT: 2.0
  cache_spacing_m: 0.0           # m, lattice cache off: exact evaluation (0.02 m recommended when motion revisits places)
  cache_max_mb: 512              # MB, the cache's memory bound when on
  disturbances:
    - type: ice_rink
      name: cooling_pipes
      corner: [-30.0, -15.0]       # m, x y of the first pipe's start
      size_m: [60.0, 30.0]         # m
      pipe_axis: x                 # pipes along G's x axis
      pipe_spacing_m: 0.1          # m
      depth_m: 0.05                # m below the ice surface z = 0
      segment_length_m: 1.0        # m, pieces of uniform remanent magnetisation
      remanent_sigma_Am: 4.0       # A m^2/m, 1-sigma per axis per piece
      induced_Am2_per_uT_m: 0.2    # A m^2/m per uT of earth field along the pipe
      cutoff_m: 4.0                # m, far-field cut-off of the random remanent pieces (smooth; the induced part of
                                   # every whole pipe is summed exactly): 0.26 uT RMS, 0.41 uT max vs the exact sum
