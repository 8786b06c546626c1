# A motion-capture lab with a magnetically clean floor: the earth field only. The default origin (Innsbruck) and
# the default earth field (IGRF-13 at Munich, 2020.0, rounded: docs/virtual_suit.md).
description: "lab, magnetically clean"
origin: {name: Innsbruck, latitude_deg: 47.2692, longitude_deg: 11.4041, height_m: 574}
gravity_mps2: 9.81
magnetic: clean_lab
