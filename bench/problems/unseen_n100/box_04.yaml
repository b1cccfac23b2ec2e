# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_04
environment: iss
start:
  position: [11.1752303, -7.4992866, 4.4149698]
  orientation: [-0.6262729, -0.1067258, 0.4785409, 0.6061274]
goal:
  position: [11.0623408, -8.5443647, 5.4409956]
  orientation: [0.6558638, -0.3832696, 0.4779728, 0.4410092]
obstacles:
- min: [10.9009367, -8.1523431, 4.6708851]
  max: [11.2945866, -7.8440107, 5.1680923]
