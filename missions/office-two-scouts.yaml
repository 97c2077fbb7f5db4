# Two sensing robots with goals in different branches of a branching office floor: scout_room
# films the meeting room behind the north branch's door while scout_east inspects the far east
# end of the corridor, each streaming to the access point (two flows, a_min 0.4 each). Three
# support robots are shared between the flows: the planner joins the access point and both
# goals by a tree of corridors and places relays along it (docs/missions.md).
# Channel as in levine-corner (L0 = -43 dBm, 6 dB per wall, saturating variance).
# Stream load: 15 frames/s of 100 bytes, by the rule of docs/reproduction.md (H.264 Level 1's
# QCIF picture rate, one radio frame a picture); a_min is the share of it that must arrive.
name: office-two-scouts
description: Two scouts to the meeting room and the east end, streaming to the access point.
map: ../maps/office-branches.yaml
robots:
  - {id: ap, role: access_point, start: [0.8, 1.0]}
  - {id: scout_east, role: sensing, start: [2.0, -0.2]}
  - {id: scout_room, role: sensing, start: [2.0, 1.0]}
  - {id: relay1, role: support, start: [3.2, -0.2]}
  - {id: relay2, role: support, start: [3.2, 1.0]}
  - {id: relay3, role: support, start: [3.2, 2.2]}
flows:
  - {source: scout_room, destination: ap, a_min: 0.4, confidence: 0.8, load_fps: 15, payload_bytes: 100}
  - {source: scout_east, destination: ap, a_min: 0.4, confidence: 0.8, load_fps: 15, payload_bytes: 100}
task:
  goals:
    - {robot: scout_room, at: room, tolerance: 0.5}
    - {robot: scout_east, at: east, tolerance: 0.5}
channel:
  model: fink
  l0_dbm: -43.0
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
  duration: 200.0
