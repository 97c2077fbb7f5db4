name: depot-east
description: 'real SLAM map depot: east'
map: depot.yaml
robots:
- id: ap
  role: access_point
  start:
  - 1.975
  - 2.025
- id: scout1
  role: sensing
  start:
  - 1.975
  - 3.225
  radius: 0.23
- id: relay1
  role: support
  start:
  - 3.175
  - 2.025
  radius: 0.23
- id: relay2
  role: support
  start:
  - 1.125
  - 1.175
  radius: 0.23
- id: relay3
  role: support
  start:
  - 0.875
  - 2.525
  radius: 0.23
- id: relay4
  role: support
  start:
  - 3.175
  - 3.225
  radius: 0.23
- id: relay5
  role: support
  start:
  - 0.875
  - 3.775
  radius: 0.23
- id: relay6
  role: support
  start:
  - 3.875
  - 1.025
  radius: 0.23
- id: relay7
  role: support
  start:
  - 2.575
  - 4.275
  radius: 0.23
flows:
- source: scout1
  destination: ap
  a_min: 0.4
  confidence: 0.8
task:
  goals:
  - robot: scout1
    at: east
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
