# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_07
environment: iss
start:
  position: [10.7417351, -5.4738401, 5.0412101]
  orientation: [-0.3800718, 0.1812885, 0.4215623, 0.8030972]
goal:
  position: [11.1089958, -8.3823422, 5.2762092]
  orientation: [-0.3800718, 0.1812885, 0.4215623, 0.8030972]
obstacles:
- min: [10.772423, -7.12347, 5.0793671]
  max: [11.0783571, -6.7823397, 5.3159819]
