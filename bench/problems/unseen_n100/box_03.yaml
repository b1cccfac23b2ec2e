# An unseen ISS problem with one training-size box across the middle of the straight line (issue 19's check set), default N = 100.
name: unseen_box_03
environment: iss
start:
  position: [10.7137862, -7.9902604, 5.2550942]
  orientation: [0.4513604, 0.5903568, -0.669073, 0.0096923]
goal:
  position: [10.7618881, -3.9018978, 4.3047865]
  orientation: [-0.4301827, -0.4093015, 0.7284277, 0.3417721]
obstacles:
- min: [10.6218001, -6.1468657, 4.6522505]
  max: [10.8434039, -5.795197, 4.9243632]
