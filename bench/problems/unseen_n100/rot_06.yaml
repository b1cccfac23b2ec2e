# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_06
environment: iss
start:
  position: [10.8910684, -5.4317831, 5.1510722]
  orientation: [0.8488991, -0.4838509, 0.2127409, 6.7e-05]
goal:
  position: [10.7022267, -3.4427915, 4.5498779]
  orientation: [0.8927617, 0.2121505, -0.3906298, 0.0733281]
