# Every aiding sensor on, with the defaults of each module (docs/aiding_synthesis.md).
description: "every aiding sensor, defaults"
gnss: {}
uwb: {}
lpm: {}
baro: {}
insoles: {}
markers: {}
