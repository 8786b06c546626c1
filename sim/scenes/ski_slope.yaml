# A giant-slalom run: serpentine turns down a 20 deg slope at about 15 m/s (sim/paths/ski_slope.yaml). Outdoors, the
# magnetic field is the earth's, here the approximate main field of the Tyrolean Alps (inclination ~64 deg,
# declination ~4 deg, ~48.5 uT; round values of the IGRF, not a survey: check a model such as the NOAA WMM
# calculator for real work). The origin is the top of the run.
description: "ski slope, Tyrol: GNSS-aided giant slalom"
origin: {name: Kitzbuehel, latitude_deg: 47.4249, longitude_deg: 12.3756, height_m: 1650}
gravity_mps2: 9.81
magnetic:
  inclination_deg: 64.0
  declination_deg: 4.0
  magnitude_uT: 48.5
path: ski_slope
