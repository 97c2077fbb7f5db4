name: bad
map: ../../../maps/levine-grw.yaml
robots:
  - {id: ap, role: access_point, start: [0.8, 1.0]}
  - {id: relay, role: support, start: [2.0, 1.0]}
  - {id: sensing, role: sensing, start: [3.2, 1.0]}
flows:
  - {source: sensing, destination: ap, a_min: 0.5, confidence: 0.8}
channel: {model: polynomial, l: 8, u: 8}
task:
  goals:
    - {robot: sensing, at: C}
