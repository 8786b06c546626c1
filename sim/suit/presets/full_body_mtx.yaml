# The full 17-sensor suit with the Xsens MTx error preset (sim/errors/presets/xsens_mtx.yaml) at 120 Hz, the
# classic wired MVN suit; random mounting errors as the default (1 cm, 3 deg). The suit the full-body engine's
# figures in docs/body_engine.md are measured with.
description: "full body, Xsens MTx, 120 Hz"
model: human23
sensors: full_body
rate_hz: 120
error_preset: xsens_mtx
