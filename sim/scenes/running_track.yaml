# A 400 m athletics track at 5 m/s (sim/paths/running_track.yaml), outdoors, earth field only.
description: "400 m running track"
origin: {name: Innsbruck, latitude_deg: 47.2692, longitude_deg: 11.4041, height_m: 574}
gravity_mps2: 9.81
magnetic: clean_lab
path: running_track
