# A magnetically clean laboratory: the earth field only (IGRF-13 at Munich, 48.14 N 11.58 E, epoch 2020.0, rounded:
# inclination 64 deg, declination +3 deg (east), 48.5 uT). docs/virtual_suit.md, "Magnetic environment".
magnetic:
  description: "clean lab: earth field only"
  inclination_deg: 64.0
  declination_deg: 3.0
  magnitude_uT: 48.5
  disturbance_threshold_uT: 2.0
