# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_11
environment: iss
start:
  position: [10.8177565, -3.2085779, 4.4440754]
  orientation: [-0.5075609, 0.8315445, -0.1624395, 0.1566178]
goal:
  position: [11.2224473, -7.9491759, 5.3053834]
  orientation: [0.0478411, 0.3357854, 0.8772784, 0.3396203]
