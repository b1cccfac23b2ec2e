# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_01
environment: iss
start:
  position: [11.391278, -4.837475, 4.7914607]
  orientation: [0.1365732, -0.2174858, -0.5937185, 0.7625916]
goal:
  position: [10.9437117, -7.8354237, 4.7952972]
  orientation: [0.1365732, -0.2174858, -0.5937185, 0.7625916]
obstacles:
- min: [10.9237919, -6.5628384, 4.6438817]
  max: [11.3564612, -6.1185655, 4.8922398]
