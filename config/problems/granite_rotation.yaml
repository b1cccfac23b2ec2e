# Granite table: planar move with a 180 degree yaw (z, roll and pitch are fixed by the table).
name: granite_rotation
environment: granite
start:
  position: [-0.4, 0.4, -0.675]
  orientation: [0.0, 0.0, 0.0, 1.0]
goal:
  position: [0.4, -0.3, -0.675]
  orientation: [0.0, 0.0, 1.0, 0.0]
num_knots: 40
