# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_03
environment: iss
start:
  position: [11.2392937, -4.6949266, 5.4457129]
  orientation: [-0.677917, -0.4017955, -0.6088218, 0.091241]
goal:
  position: [10.4420403, -5.5161112, 5.4160223]
  orientation: [-0.0289515, 0.1040446, -0.0628027, 0.9921655]
