# The nav2 warehouse world mapped with SLAM (ros-navigation/navigation2, Apache-2.0; README.md).
image: warehouse.png
mode: trinary
resolution: 0.03
origin:
- -15.1
- -25.0
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.1
name: warehouse
locations:
  north:
  - 0.005
  - 20.015
  aisle:
  - -4.015
  - -14.995
  east:
  - 12.005
  - 0.005
  northwest:
  - -11.485
  - 9.995
