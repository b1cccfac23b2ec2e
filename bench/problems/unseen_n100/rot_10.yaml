# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_10
environment: iss
start:
  position: [11.0800075, -6.5021858, 5.0212993]
  orientation: [-0.0457826, 0.0561638, 0.4627204, 0.883538]
goal:
  position: [11.0117649, -5.1912463, 5.2371409]
  orientation: [0.1998273, 0.4257285, 0.4109599, 0.7809842]
