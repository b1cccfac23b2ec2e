# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_04
environment: iss
start:
  position: [11.0326048, -6.7502266, 4.9863981]
  orientation: [-0.696782, -0.5635846, -0.2487051, 0.3674411]
goal:
  position: [10.9020212, -8.6318128, 5.0566938]
  orientation: [-0.6765848, -0.7257106, -0.0166045, 0.1236986]
