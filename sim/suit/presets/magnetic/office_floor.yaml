# An office on a reinforced-concrete floor, with a steel column: the common indoor case of a field that varies by a
# few uT near the floor and decays with height. docs/virtual_suit.md, "Magnetic environment" (magnitudes there).
magnetic:
  description: "office: rebar mesh 0.2 m under the floor, a steel column"
  inclination_deg: 64.0
  declination_deg: 3.0
  magnitude_uT: 48.5
  disturbance_threshold_uT: 2.0
  cache_spacing_m: 0.0       # m, lattice cache off: exact evaluation (0.02 m recommended when motion revisits places)
  disturbances:
    - type: steel_floor
      name: rebar_mesh
      corner: [-10.0, -10.0]     # m, x y of the first mesh node
      size_m: [20.0, 20.0]       # m
      depth_m: 0.1               # m below the floor z = 0
      spacing_m: 0.2             # m, mesh pitch (one dipole per crossing)
      moment_sigma_Am2: 0.2      # A m^2, remanent moment per crossing, 1-sigma per axis
      induced_Am2_per_uT: 0.002  # A m^2 per uT of earth field, induced per crossing
      cutoff_m: 2.0              # m, far-field cut-off (smooth)
    - type: steel_beam
      name: column
      start: [4.0, 3.0, -0.3]    # m
      end: [4.0, 3.0, 3.0]       # m
      moment_per_m_Am: 5.0       # A m^2/m, remanent, along start -> end
      induced_Am2_per_uT_m: 1.0  # A m^2/m per uT of earth field along the axis
