# The office floor of issue 12.5: a ring corridor (2 m wide) around a block, three rooms
# behind 1 m doors off it, the access point in one corner and three supports. A patrol
# through the three rooms: no fixed placement of the supports serves it (the old planner
# failed with "infeasible ... fails at leader"), so the lap is served in runs.
#   .venv/bin/python bench/patrol.py --mission bench/maps/office-ring.yaml --laps 2
name: office-ring
description: patrol through three rooms off a ring corridor, three supports (issue 12.5)
map: office-ring-map.yaml
robots:
  - {id: ap, role: access_point, start: [1.0, 1.0]}
  - {id: s1, role: support, start: [1.0, 3.0]}
  - {id: s2, role: support, start: [1.0, 4.5]}
  - {id: s3, role: support, start: [1.0, 6.0]}
  - {id: leader, role: sensing, start: [1.0, 7.5]}
flows:
  - {source: leader, destination: ap, a_min: 0.3, confidence: 0.8}
task:
  patrol: {robot: leader, sequence: [A, B, C], laps: 2}
channel: {model: fink, l0_dbm: -43.0, variance: saturating, wall_loss_db: 6.0}
simulation:
  duration: 2000.0
