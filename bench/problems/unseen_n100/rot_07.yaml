# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_07
environment: iss
start:
  position: [10.5308683, -6.8572163, 5.1023444]
  orientation: [-0.1067664, 0.7558137, -0.2580878, 0.5922307]
goal:
  position: [11.4193532, -7.5281848, 4.3868196]
  orientation: [-0.3922507, 0.5943552, 0.1048883, 0.6941756]
