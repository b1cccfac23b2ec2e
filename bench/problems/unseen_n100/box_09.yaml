# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_09
environment: iss
start:
  position: [11.1564582, -6.5257996, 4.6238926]
  orientation: [0.0707631, -0.9025495, 0.0732554, 0.4183665]
goal:
  position: [11.0195572, -8.4864654, 4.701142]
  orientation: [0.5274359, 0.6560231, -0.4690375, 0.2672993]
obstacles:
- min: [10.916024, -7.7203802, 4.4891865]
  max: [11.1854499, -7.293394, 4.8571286]
