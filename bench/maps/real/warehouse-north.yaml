name: warehouse-north
description: 'real SLAM map warehouse: north'
map: warehouse.yaml
robots:
- id: ap
  role: access_point
  start:
  - -11.995
  - -21.985
- id: scout1
  role: sensing
  start:
  - -11.275
  - -21.025
  radius: 0.23
- id: relay1
  role: support
  start:
  - -12.955
  - -21.265
  radius: 0.23
- id: relay2
  role: support
  start:
  - -12.955
  - -22.705
  radius: 0.23
- id: relay3
  role: support
  start:
  - -11.275
  - -22.945
  radius: 0.23
- id: relay4
  role: support
  start:
  - -12.235
  - -20.275
  radius: 0.23
- id: relay5
  role: support
  start:
  - -12.235
  - -23.695
  radius: 0.23
- id: relay6
  role: support
  start:
  - -13.945
  - -21.985
  radius: 0.23
- id: relay7
  role: support
  start:
  - -10.075
  - -22.705
  radius: 0.23
flows:
- source: scout1
  destination: ap
  a_min: 0.4
  confidence: 0.8
task:
  goals:
  - robot: scout1
    at: north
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
