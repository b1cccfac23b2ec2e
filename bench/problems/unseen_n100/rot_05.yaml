# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_05
environment: iss
start:
  position: [10.5422664, -3.9115285, 4.6731878]
  orientation: [-0.2190603, 0.7535386, 0.1630398, 0.5980051]
goal:
  position: [11.0369269, -7.5778039, 4.8131709]
  orientation: [0.3301934, 0.6817916, 0.1959782, 0.6226757]
