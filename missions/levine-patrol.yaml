# Paper section 5: a leader repeatedly patrols the hallway (A, B, C, D, E, B, C) for 20 laps
# while streaming low-quality video (a_min 0.3) to the access point. The planner chooses
# stations for the three support robots so that they barely move during the deployment.
# Channel: L0 by the rule of docs/missions.md (the smallest L0 on a 1 dB grid from -53 dBm whose
# seed-0 plan has a robust slack of at least twice the planning margin at its weakest waypoint):
# -37 dBm (slack 0.119 there; from -52 to -38 dBm the patrol plans keep their weakest slack at
# 0.050-0.068, the placement holding a station at the margin). 6 dB per wall and the saturating
# variance as in levine-corner; before the shared medium the mission had L0 = -43 dBm.
# Stream load: 15 frames/s of 100 bytes, by the rule of docs/reproduction.md (H.264 Level 1's
# QCIF picture rate, one radio frame a picture); a_min is the share of it that must arrive.
name: levine-patrol
description: Leader patrols A-B-C-D-E-B-C for 20 laps, streaming to the access point.
map: ../maps/levine-grw.yaml
robots:
  - {id: ap, role: access_point, start: [0.8, 1.0]}
  - {id: support1, role: support, start: [2.0, 0.5]}
  - {id: support2, role: support, start: [2.0, 1.5]}
  - {id: support3, role: support, start: [3.2, 0.5]}
  - {id: leader, role: sensing, start: [3.2, 1.5]}
flows:
  - {source: leader, destination: ap, a_min: 0.3, confidence: 0.8, load_fps: 15, payload_bytes: 100}
task:
  patrol:
    robot: leader
    sequence: [A, B, C, D, E, B, C]
    laps: 20
    tolerance: 0.5
channel:
  model: fink
  l0_dbm: -37.0
  variance: saturating
  wall_loss_db: 6.0
planner:
  margin: 0.05
simulation:
  duration: 4000.0
