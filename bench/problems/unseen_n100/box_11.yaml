# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_11
environment: iss
start:
  position: [10.5377164, -6.8849423, 4.6981556]
  orientation: [-0.520492, 0.8428902, 0.0577098, 0.123668]
goal:
  position: [10.7637714, -5.6539951, 4.7552074]
  orientation: [-0.5926835, 0.2439872, -0.5074612, 0.5759163]
obstacles:
- min: [10.4985575, -6.4604148, 4.4995433]
  max: [10.8414862, -6.0930818, 4.9870113]
