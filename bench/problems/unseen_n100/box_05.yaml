# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_05
environment: iss
start:
  position: [11.1543975, -4.6928656, 4.7038595]
  orientation: [-0.6603292, -0.2332912, -0.6995597, 0.1419744]
goal:
  position: [10.9023759, -7.7121937, 4.4391189]
  orientation: [-0.8733338, -0.4276943, 0.1377912, 0.1880937]
obstacles:
- min: [10.8663325, -6.3928353, 4.4403603]
  max: [11.1555387, -6.052678, 4.7851026]
