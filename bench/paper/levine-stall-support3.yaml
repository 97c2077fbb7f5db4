# A variant of the bundled levine-stall for the reproduction of section 4.2 (bench/paper).
#
# In levine-stall, support2 stalls when it first comes within 1 m of C (the middle of the lower
# hallway); but support2's station is 1.7 m past C, so it gets there late (58-64 s into a
# 66-78 s drive) when the sensing robot is already 9-10 m up the east corridor: the stall
# barely perturbs the formation. Here support3, whose station is at the corner (D), stalls when
# it reaches C (36-40 s in), while the sensing robot is still short of the corner: the stalled
# robot is far from where the plan needs it, the situation the paper describes.
# Channel as levine-stall's (L0 = -45 dBm by the rule of docs/missions.md; -46, and -43 before).
name: levine-stall-support3
description: As levine-stall, but support3 (the corner relay) stalls for 120 s mid-hallway.
map: ../../maps/levine-grw.yaml
robots:
  - {id: ap, role: access_point, start: [0.8, 1.0]}
  - {id: support1, role: support, start: [2.0, 0.5]}
  - {id: support2, role: support, start: [2.0, 1.5]}
  - {id: support3, role: support, start: [3.2, 0.5]}
  - {id: sensing, role: sensing, start: [3.2, 1.5]}
flows:
  - {source: sensing, destination: ap, a_min: 0.5, confidence: 0.8}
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
      robot: support3
      trigger: {at_point: C, within: 1.0}
      duration: 120.0
