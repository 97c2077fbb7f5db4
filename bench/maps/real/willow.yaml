# Willow Garage office, a real laser SLAM map (turtlebot/turtlebot_apps, BSD; see README.md).
image: willow.png
resolution: 0.1
origin:
- 0.0
- 0.0
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
name: willow
locations:
  north:
  - 33.05
  - 52.95
  west:
  - 8.95
  - 29.95
  lab:
  - 39.95
  - 39.95
  south:
  - 27.65
  - 7.95
  hall:
  - 23.95
  - 21.95
