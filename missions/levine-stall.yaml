# Paper section 4.2: as levine-corner, but support2's motor stalls for 120 s when it
# reaches the middle of the lower hallway. Otherwise the same: drive the sensing robot from the lower-left start area around the corner
# into the east corridor while it streams video to the access point (a_min 0.5).
#
# Channel: the radio's strength L0 is fixed by the rule of docs/missions.md (the smallest L0 on a
# 1 dB grid from -53 dBm whose seed-0 plan has a robust slack of at least twice the planning
# margin at its weakest waypoint): -45 dBm (slack 0.119 there; re-applied for the waypoint times of
# issue 11, -46 dBm before). The building (n = 2.52, 6 dB per
# wall), the receiver (-70 dBm) and the saturating variance (a d / (b + d))^2 stay; before the
# shared medium the mission had L0 = -43 dBm.
# Stream load: 15 frames/s of 100 bytes, by the rule of docs/reproduction.md (H.264 Level 1's
# QCIF picture rate, one radio frame a picture); a_min is the share of it that must arrive.
name: levine-stall
description: As levine-corner, with a 120 s motor stall of a support robot mid-hallway.
map: ../maps/levine-grw.yaml
robots:
  - {id: ap, role: access_point, start: [0.8, 1.0]}
  - {id: support1, role: support, start: [2.0, 0.5]}
  - {id: support2, role: support, start: [2.0, 1.5]}
  - {id: support3, role: support, start: [3.2, 0.5]}
  - {id: sensing, role: sensing, start: [3.2, 1.5]}
flows:
  - {source: sensing, destination: ap, a_min: 0.5, confidence: 0.8, load_fps: 15, payload_bytes: 100}
task:
  goals:
    - {robot: sensing, at: goal, tolerance: 0.5}
channel:
  model: fink
  l0_dbm: -45.0
  path_loss_exponent: 2.52
  noise_dbm: -70.0
  variance: saturating
  var_a: 0.2
  var_b: 6.0
  wall_loss_db: 6.0
planner:
  margin: 0.05
  time_limit: 30.0
simulation:
  duration: 400.0
  events:
    - type: motor_stall
      robot: support2
      trigger: {at_point: C, within: 1.0}
      duration: 120.0
