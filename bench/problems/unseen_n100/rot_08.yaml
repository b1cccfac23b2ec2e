# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_08
environment: iss
start:
  position: [10.3065562, -5.1995852, 5.2356898]
  orientation: [0.3478055, -0.8537397, 0.3285751, 0.2054222]
goal:
  position: [10.7503026, -7.4265301, 4.49724]
  orientation: [-0.5383535, 0.812453, -0.1308219, 0.1816073]
