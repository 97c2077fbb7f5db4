name: willow-west-hall
description: 'real SLAM map willow: west, hall'
map: willow.yaml
robots:
- id: ap
  role: access_point
  start:
  - 21.15
  - 42.55
- id: scout1
  role: sensing
  start:
  - 21.05
  - 41.15
  radius: 0.23
- id: scout2
  role: sensing
  start:
  - 21.75
  - 40.15
  radius: 0.23
- id: relay1
  role: support
  start:
  - 20.55
  - 39.95
  radius: 0.23
- id: relay2
  role: support
  start:
  - 19.35
  - 39.55
  radius: 0.23
- id: relay3
  role: support
  start:
  - 21.25
  - 38.95
  radius: 0.23
- id: relay4
  role: support
  start:
  - 22.45
  - 38.65
  radius: 0.23
- id: relay5
  role: support
  start:
  - 20.05
  - 38.55
  radius: 0.23
- id: relay6
  role: support
  start:
  - 18.15
  - 39.15
  radius: 0.23
flows:
- source: scout1
  destination: ap
  a_min: 0.2
  confidence: 0.8
- source: scout2
  destination: ap
  a_min: 0.2
  confidence: 0.8
task:
  goals:
  - robot: scout1
    at: west
    tolerance: 0.5
  - robot: scout2
    at: hall
    tolerance: 0.5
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
