# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_08
environment: iss
start:
  position: [10.5895845, -3.5406749, 4.2177666]
  orientation: [0.8485423, 0.1673799, -0.4551107, 0.2117407]
goal:
  position: [11.3432005, -7.2560087, 5.1462266]
  orientation: [-0.9585062, -0.2762089, -0.0316761, 0.0630171]
obstacles:
- min: [10.904445, -5.485187, 4.5181157]
  max: [11.0636232, -5.2150722, 4.8299653]
