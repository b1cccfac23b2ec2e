# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_02
environment: iss
start:
  position: [10.5449224, -5.885319, 4.263825]
  orientation: [-0.0153036, -0.1743434, 0.5288438, 0.8304785]
goal:
  position: [11.2768885, -8.5026345, 4.5719443]
  orientation: [-0.0588849, -0.7265691, 0.3254052, 0.6022802]
