# A map whose named location 'blocked' is in free space, 5 cm from a wall: no robot disc fits there.
name: location-in-wall
free:
  - [0.0, 0.0, 8.0, 2.0]
locations:
  goal: [6.0, 1.0]
  blocked: [4.0, 1.95]
