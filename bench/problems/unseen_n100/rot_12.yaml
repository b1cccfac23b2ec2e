# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_12
environment: iss
start:
  position: [11.4845717, -3.3875894, 4.5204753]
  orientation: [0.0928815, 0.4330659, 0.8574402, 0.2619604]
goal:
  position: [11.1450259, -8.1729336, 5.4015554]
  orientation: [0.6897323, 0.5331082, -0.4571181, 0.1763747]
