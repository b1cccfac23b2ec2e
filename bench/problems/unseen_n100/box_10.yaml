# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_10
environment: iss
start:
  position: [10.8652668, -8.641762, 5.3546608]
  orientation: [-0.8003709, -0.1311024, 0.084617, 0.5788424]
goal:
  position: [11.1365435, -5.3386754, 4.3804423]
  orientation: [-0.8003709, -0.1311024, 0.084617, 0.5788424]
obstacles:
- min: [10.9019127, -7.2381833, 4.6240127]
  max: [11.1416044, -6.8425202, 4.9976998]
