# An office or a gym on a reinforced-concrete floor with a steel beam: the field near the floor is disturbed by
# about 10 uT, at hip height by well under 1 uT (docs/virtual_suit.md, office_floor preset).
description: "office floor: rebar and a steel beam"
origin: {name: Innsbruck, latitude_deg: 47.2692, longitude_deg: 11.4041, height_m: 574}
gravity_mps2: 9.81
magnetic: office_floor
