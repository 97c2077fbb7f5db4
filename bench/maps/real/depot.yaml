# The nav2 depot world mapped with SLAM (ros-navigation/navigation2, Apache-2.0; README.md).
image: depot.png
mode: trinary
resolution: 0.05
origin:
- 0.0
- 0.0
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
name: depot
locations:
  east:
  - 27.975
  - 12.975
  southeast:
  - 26.975
  - 1.475
  north:
  - 9.975
  - 13.475
  middle:
  - 19.875
  - 7.375
