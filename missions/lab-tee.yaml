# A small mission on the occupancy-grid map: one relay helps a sensing robot reach the top of
# the T's stem. Default thesis channel with walls; a_min 0.3.
# Stream load: 15 frames/s of 100 bytes, by the rule of docs/reproduction.md (H.264 Level 1's
# QCIF picture rate, one radio frame a picture); a_min is the share of it that must arrive.
name: lab-tee
description: One relay, a sensing robot to the top of the T (grid map example).
map: ../maps/lab-tee.yaml
robots:
  - {id: ap, role: access_point, start: [1.5, 1.5]}
  - {id: relay, role: support, start: [2.3, 1.0]}
  - {id: scout, role: sensing, start: [2.3, 2.0]}
flows:
  - {source: scout, destination: ap, a_min: 0.3, confidence: 0.7, load_fps: 15, payload_bytes: 100}
task:
  goals:
    - {robot: scout, at: top, tolerance: 0.4}
channel:
  model: fink
  l0_dbm: -43.0
  variance: saturating
  wall_loss_db: 6.0
