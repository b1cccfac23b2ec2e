# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_02
environment: iss
start:
  position: [11.3967106, -4.5307986, 5.2189596]
  orientation: [0.4620578, 0.198141, 0.7841697, 0.363759]
goal:
  position: [11.4291463, -7.2110472, 5.1765089]
  orientation: [0.4620578, 0.198141, 0.7841697, 0.363759]
obstacles:
- min: [11.2820998, -5.9787329, 4.9997027]
  max: [11.4705952, -5.7736385, 5.3661495]
