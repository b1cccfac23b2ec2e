# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_06
environment: iss
start:
  position: [10.957924, -3.2630748, 4.4677289]
  orientation: [-0.3549993, -0.3066035, 0.8799135, 0.075644]
goal:
  position: [11.061458, -6.8926697, 4.8618213]
  orientation: [-0.3549993, -0.3066035, 0.8799135, 0.075644]
obstacles:
- min: [10.7794599, -5.2628931, 4.507215]
  max: [11.132017, -4.867197, 4.8243335]
