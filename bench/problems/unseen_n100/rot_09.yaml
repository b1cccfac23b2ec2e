# An unseen ISS rotation (issue 19's check set), default N = 100.
name: unseen_rot_09
environment: iss
start:
  position: [11.1291595, -3.881156, 4.205185]
  orientation: [-0.6466679, -0.5419639, -0.5325366, 0.0670857]
goal:
  position: [10.7869167, -5.9439143, 4.4035451]
  orientation: [-0.3322166, 0.2028077, -0.7343539, 0.5560805]
