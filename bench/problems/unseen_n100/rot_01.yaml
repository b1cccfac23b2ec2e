# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_01
environment: iss
start:
  position: [11.1910341, -7.5690191, 5.248527]
  orientation: [0.4070649, 0.103427, -0.1516541, 0.8947637]
goal:
  position: [10.4167148, -7.270966, 4.8277273]
  orientation: [0.1823933, 0.5396018, -0.6817517, 0.4591048]
