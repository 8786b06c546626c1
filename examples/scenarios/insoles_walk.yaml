# The walk with pressure insoles on the full-body engine (docs/aiding_scenarios.md, "Insoles and UWB"): each insole
# holds the point of its foot under the measured centre of pressure at rest while the foot is loaded, and reports
# its stance and swing to the body's contact detector (contact_evidence, default true: the foot site nearest the CoP
# is a contact while loaded, none while unloaded; docs/contact_detection.md "Force evidence").
#   kinetrack simulate --motion data/mocap/cmu_02_01_walk.bvh --suit full_body_mtx --aiding insoles --duration 20 \
#       -o /tmp/ins/walk.ktr --created 2026-01-01T00:00:00Z
#   kinetrack process /tmp/ins/walk.ktr -o /tmp/ins/out --declination 3 --aiding examples/scenarios/insoles_walk.yaml -q
#   kinetrack evaluate body --truth /tmp/ins/walk_truth.ktr --est /tmp/ins/out/results.ktr
description: "walk with pressure insoles (force-based stance, zero velocity at the CoP)"
aiding:
  - type: insoles
    name: insole_right
    stream: insole_right
    segment: RightFoot           # explicit: on the body an empty segment is the pelvis
    gate_probability: 0
    zero_velocity_point: cop
    zupt_sigma_mps: 0.1
    contact_evidence: true       # (the default) stance / swing into the contact detector
  - type: insoles
    name: insole_left
    stream: insole_left
    segment: LeftFoot
    gate_probability: 0
    zero_velocity_point: cop
    zupt_sigma_mps: 0.1
    contact_evidence: true
