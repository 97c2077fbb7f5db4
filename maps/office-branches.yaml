# A branching office floor drawn for commsnav: a 30 m east-west corridor (2 m wide) leaving a
# start room at its west end, a north branch at x = 12 m that ends in a meeting room behind a
# 1 m door, and a dead-end branch going south at x = 20 m. Solid walls between the corridor and
# the room attenuate the radio (one wall per solid region crossed).
name: office-branches
note: synthetic branching map made for commsnav's multi-goal example
free:
  - [0.0, -1.2, 5.0, 3.2]       # start room
  - [0.0, 0.0, 30.0, 2.0]       # main corridor
  - [11.0, 2.0, 13.0, 10.0]     # north branch
  - [11.5, 10.0, 12.5, 10.2]    # door
  - [9.0, 10.2, 15.0, 14.2]     # meeting room
  - [19.0, -5.0, 21.0, 0.0]     # dead end, south
locations:
  room: [13.5, 12.5]
  east: [29.0, 1.0]
  dead_end: [20.0, -4.0]
  junction: [12.0, 1.0]
